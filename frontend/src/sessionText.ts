/**
 * A session's record in words, English or Chinese: why it ended (`end_reason` + `end_detail`, DESIGN section 6,
 * the way backend/exports/report.py's `end_reason_text` says it: "Stopped by the safety supervisor: the hand left the
 * path by 112 mm (limit 100 mm)"), the dose it gave (`dose`), a parameter change (old -> new, by whom), and a
 * training plan ("Active on the Motor 3-DOF · Straight reach at 50 mm/s · 10 min per session"), never
 * `speed_m_s = 0.05`.
 *
 * Pure: i18n's formatting only (no DOM, no fetch).
 */
import type { Plan, SessionEvent, SessionInfo } from "./api";
import { eventKindLabel, formatDuration, formatNumber, hasKey, jointLabel, lang, t, trimNum, type Key, type Lang } from "./i18n";
import { TRAJ_FIELD_LABELS, TRAJ_LABELS } from "./trajectory";

type Detail = Record<string, unknown>;
const RAD2DEG = 180 / Math.PI;

const num = (v: unknown): number | null => (typeof v === "number" && Number.isFinite(v) ? v : null);

/** "you" for the signed-in user, "user 3" for anyone else. */
export function whoText(userId: unknown, me: number | string | undefined, l: Lang = lang.get()): string {
  if (userId === null || userId === undefined || userId === "") return "";
  return me !== undefined && String(me) === String(userId) ? t("who_you", undefined, l) : t("who_user", { id: String(userId) }, l);
}

export function modeText(mode: string, l: Lang = lang.get()): string {
  return hasKey(`mode_${mode}`) ? t(`mode_${mode}` as Key, undefined, l) : mode;
}

export function deviceText(device: string, l: Lang = lang.get()): string {
  return hasKey(`device_${device}`) ? t(`device_${device}` as Key, undefined, l) : device;
}

/** A per-joint value of `end_detail` for the joint the detail names (the supervisor's vectors are per joint). */
function jointValue(detail: Detail, key: string, jointNames: readonly string[]): number | null {
  const v = detail[key];
  if (!Array.isArray(v)) return num(v);
  const j = String(detail.joint ?? "").toLowerCase();
  const i = jointNames.map((n) => n.toLowerCase()).indexOf(j);
  return i >= 0 && i < v.length ? num(v[i]) : null;
}

export interface EndContext {
  /** the signed-in user's id ("by you") */
  me?: number | string;
  /** the device's joint names, to read per-joint values */
  jointNames?: readonly string[];
  /** the plan's minutes per session (or the session's planned duration / 60) */
  plannedMin?: number | null;
  l?: Lang;
}

/** The session's planned length in minutes: its own `duration_s` (a plan's minutes or an override), else the plan's. */
export function plannedMinutes(s: Pick<SessionInfo, "config">, plan?: Pick<Plan, "minutes_per_session"> | null): number | null {
  const d = num((s.config as Detail | undefined)?.duration_s);
  if (d !== null) return d / 60;
  return num(plan?.minutes_per_session) ?? null;
}

/** Why the session ended, in one sentence; null while it has not. */
export function endReasonText(s: Pick<SessionInfo, "end_reason" | "end_detail" | "dose" | "fault_reason" | "state">, ctx: EndContext = {}): string | null {
  const l = ctx.l ?? lang.get();
  const tt = (k: Key, v?: Record<string, string | number>) => t(k, v, l);
  const reason = s.end_reason;
  if (!reason) return null;
  const detail = (s.end_detail ?? {}) as Detail;
  const who = whoText(detail.user_id, ctx.me, l);
  const cause = String(detail.cause ?? s.fault_reason ?? "") || "—";
  const minutes = ctx.plannedMin ?? null;
  const m = minutes !== null ? trimNum(Math.round(minutes * 10) / 10) : "";
  switch (reason) {
    case "completed":
      return minutes !== null ? tt("er_completed_min", { m }) : tt("er_completed");
    case "stopped": {
      const text = who ? tt("er_stopped_by", { who }) : tt("er_stopped");
      const ran = num((s.dose as Detail | null | undefined)?.running_s);
      if (minutes !== null && ran !== null && ran < minutes * 60 - 1) return tt("er_stopped_early", { text, ran: formatDuration(ran, l), m });
      return text;
    }
    case "safety_stop":
      return tt("er_safety", { what: guardText(detail, ctx.jointNames ?? [], l) });
    case "estop": {
      const src = String(detail.source ?? "");
      const where = ["stream", "rest", "device"].includes(src) ? tt(`er_src_${src}` as Key) : "";
      const head = who ? tt("er_estop_by", { who }) : tt("er_estop");
      return where ? (l === "zh" ? `${head}（${where}）` : `${head} ${where}`) : head;
    }
    case "fault":
      return tt("er_fault", { cause });
    case "interrupted":
      return tt("er_interrupted", { cause });
    case "cancelled":
      return who ? tt("er_cancelled_by", { who }) : tt("er_cancelled");
    default:
      return String(reason);
  }
}

/** What the guard that stopped the session saw, with its value and limit. */
export function guardText(detail: Detail, jointNames: readonly string[], l: Lang = lang.get()): string {
  const tt = (k: Key, v?: Record<string, string | number>) => t(k, v, l);
  const guard = String(detail.guard ?? "");
  const joint = detail.joint ? jointLabel(String(detail.joint), 0, l) : t("joint_n", { n: "?" }, l);
  if (guard === "deviation_stop") {
    const d = num(detail.deviation_m);
    const lim = num(detail.limit_m);
    const dd = d !== null ? formatNumber(d * 1000, 0) : "—";
    return lim !== null ? tt("er_deviation_limit", { d: dd, lim: formatNumber(lim * 1000, 0) }) : tt("er_deviation", { d: dd });
  }
  if (guard === "range_trip") {
    const q = jointValue(detail, "q_rad", jointNames);
    return q !== null ? tt("er_range_v", { joint, v: formatNumber(q * RAD2DEG, 1) }) : tt("er_range", { joint });
  }
  if (guard === "overspeed") {
    const v = jointValue(detail, "qdot_rad_s", jointNames);
    return v !== null ? tt("er_overspeed_v", { joint, v: formatNumber(Math.abs(v) * RAD2DEG, 0) }) : tt("er_overspeed", { joint });
  }
  if (guard === "interaction_limit") {
    const v = num(detail.value_nm);
    const lim = num(detail.limit_nm);
    return tt("er_interaction", { joint, v: v !== null ? formatNumber(Math.abs(v), 1) : "—", lim: lim !== null ? formatNumber(lim, 1) : "—" });
  }
  if (!guard) return String(detail.cause ?? "—");
  const label = eventKindLabel(`safety.${guard}`, l);
  return label === `safety.${guard}` ? guard.replace(/_/g, " ") : label;
}

// ------------------------------------------------------------------------------------------------ the dose

export interface GainDose {
  name: string;
  /** one number, or one per component (F_g: x, y, z) */
  mean: number | number[];
  min: number | number[];
  max: number | number[];
}

export interface DoseView {
  runningS: number | null;
  byMode: { mode: string; s: number }[];
  gains: GainDose[];
  touched: number | null;
  missed: number | null;
  patientWorkJ: number | null;
  robotWorkJ: number | null;
  changes: number | null;
}

const numOrVec = (v: unknown): number | number[] | null => {
  if (num(v) !== null) return v as number;
  if (Array.isArray(v) && v.every((x) => num(x) !== null)) return v as number[];
  return null;
};

/** The session's `dose` as the review shows it; null when there is none (yet). */
export function doseView(dose: unknown): DoseView | null {
  if (!dose || typeof dose !== "object") return null;
  const d = dose as Detail;
  const byModeRaw = (d.running_s_by_mode ?? {}) as Record<string, unknown>;
  const gainsRaw = (d.gains ?? {}) as Record<string, unknown>;
  const gains: GainDose[] = [];
  for (const [name, g] of Object.entries(gainsRaw)) {
    if (!g || typeof g !== "object") continue;
    const x = g as Detail;
    const mean = numOrVec(x.mean), min = numOrVec(x.min), max = numOrVec(x.max);
    if (mean !== null && min !== null && max !== null) gains.push({ name, mean, min, max });
  }
  return {
    runningS: num(d.running_s),
    byMode: Object.entries(byModeRaw).filter(([, s]) => num(s) !== null).map(([mode, s]) => ({ mode, s: s as number })),
    gains,
    touched: num(d.balls_touched),
    missed: num(d.balls_missed),
    patientWorkJ: num(d.patient_work_j),
    robotWorkJ: num(d.robot_work_j),
    changes: num(d.changes),
  };
}

/** The gains a therapist reads first; the rest follow by name. */
const GAIN_ORDER = ["K1", "K2", "F_g", "resistance_n", "kp", "ki", "kd", "gamma", "eps"];
export function sortGains(gains: GainDose[]): GainDose[] {
  const rank = (n: string) => (GAIN_ORDER.includes(n) ? GAIN_ORDER.indexOf(n) : GAIN_ORDER.length);
  return [...gains].sort((a, b) => rank(a.name) - rank(b.name) || a.name.localeCompare(b.name));
}

/** A number the way a gain is read: up to 4 significant digits, no float noise (333.33333 -> 333.3). */
export function gainNumber(v: number): string {
  if (v === 0) return "0";
  const a = Math.abs(v);
  const digits = a >= 1000 ? 0 : a >= 100 ? 1 : a >= 1 ? 2 : Math.min(6, 3 - Math.floor(Math.log10(a)));
  return trimNum(Number(v.toFixed(digits)));
}

/** "(0, 0, 3.5)" for a vector, "3.5" for a number. */
export function valueText(v: unknown): string {
  if (Array.isArray(v)) return `(${v.map((x) => (num(x) !== null ? gainNumber(x as number) : String(x))).join(", ")})`;
  if (num(v) !== null) return gainNumber(v as number);
  return v === null || v === undefined ? "—" : String(v);
}

// ---------------------------------------------------------------------------------------- parameter changes

/** A params.changed / mode.changed event as "K1 800 → 200, F_g (0, 0, 0) → (0, 0, 5) (by you)"; null for others. */
export function changeText(e: Pick<SessionEvent, "kind" | "data" | "user_id">, me?: number | string, l: Lang = lang.get(), symbol: (name: string) => string = (n) => n): string | null {
  const data = (e.data ?? {}) as Detail;
  let what = "";
  if (e.kind === "params.changed" && data.changes && typeof data.changes === "object") {
    what = Object.entries(data.changes as Record<string, unknown>)
      // a preset sends K1 and K2 together: the one it left as it was is not a change
      .filter(([, ch]) => JSON.stringify((ch as Detail | null)?.old) !== JSON.stringify((ch as Detail | null)?.new))
      .map(([name, ch]) => {
        const c = (ch ?? {}) as Detail;
        return `${symbol(name)} ${valueText(c.old)} → ${valueText(c.new)}`;
      })
      .join(", ");
  } else if (e.kind === "mode.changed" && typeof data.mode === "string") {
    what = t("change_mode", { mode: modeText(data.mode, l) }, l);
  } else return null;
  if (!what) return null;
  // assist-as-needed's own changes carry no user: said as its, so a therapist tells them from a colleague's
  const who = data.by === "adaptation" ? t("who_adaptation", undefined, l) : whoText(e.user_id, me, l);
  return who ? t("change_by", { what, who }, l) : what;
}

// --------------------------------------------------------------------------------------------- the plan

const pick = (x: { en: string; zh: string }, l: Lang) => (l === "zh" ? x.zh : x.en);

/** One trajectory setting in words with a clinician's unit: speed in mm/s, radius in mm, angles in degrees. */
export function trajSettingText(key: string, v: unknown, l: Lang = lang.get()): string {
  const label = TRAJ_FIELD_LABELS[key] ? pick(TRAJ_FIELD_LABELS[key], l) : key.replace(/_/g, " ");
  const n = num(v);
  const list = Array.isArray(v) ? v.map((x) => (num(x) !== null ? trimNum(x as number) : String(x))).join(", ") : null;
  let value: string;
  if (key.endsWith("_m_s") && n !== null) value = `${trimNum(Math.round(n * 10000) / 10)}\u2009mm/s`;
  else if (key.endsWith("_m") && n !== null) value = `${trimNum(Math.round(n * 10000) / 10)}\u2009mm`;
  else if (key.endsWith("_deg")) value = list !== null ? `${list}°` : n !== null ? `${trimNum(n)}°` : String(v);
  else if (key.endsWith("_hz")) value = `${list ?? (n !== null ? trimNum(n) : String(v))}\u2009Hz`;
  else if (key.endsWith("_s") && n !== null) value = `${trimNum(n)}\u2009s`;
  else value = list ?? (n !== null ? trimNum(n) : String(v));
  return l === "zh" ? `${label} ${value}` : `${label.toLowerCase()} ${value}`;
}

/** "Straight reach (line) · speed of the reach 50 mm/s". */
export function trajectoryText(traj: Record<string, unknown> | null | undefined, l: Lang = lang.get()): string {
  const kind = String(traj?.kind ?? "");
  const name = TRAJ_LABELS[kind] ? pick(TRAJ_LABELS[kind], l) : kind;
  const rest = Object.entries(traj ?? {}).filter(([k]) => k !== "kind").map(([k, v]) => trajSettingText(k, v, l));
  return [name, ...rest].filter(Boolean).join(" · ");
}

/** Gains in words: "K₁ 800 N/m · F_g (0, 0, 5) N"; `symbols` maps names to the shown symbol and unit. */
export function gainsText(params: Record<string, unknown> | null | undefined, describe: (name: string) => { symbol: string; unit: string } = (n) => ({ symbol: n, unit: "" }), l: Lang = lang.get()): string {
  const entries = Object.entries(params ?? {}).filter(([, v]) => v !== null && v !== undefined);
  if (!entries.length) return t("plan_gains_default", undefined, l);
  return entries
    .map(([k, v]) => {
      const d = describe(k);
      return `${d.symbol} ${valueText(v)}${d.unit ? "\u2009" + d.unit : ""}`;
    })
    .join(" · ");
}

/** The dose a plan prescribes: "10 min per session · 3 sessions a week · 20 balls per session". */
export function planDoseText(p: Pick<Plan, "minutes_per_session" | "sessions_per_week" | "target_repetitions">, l: Lang = lang.get()): string {
  const parts = [
    num(p.minutes_per_session) !== null ? t("per_session_min", { m: trimNum(p.minutes_per_session as number) }, l) : t("until_stopped", undefined, l),
    num(p.sessions_per_week) !== null ? t("per_week_n", { n: p.sessions_per_week as number }, l) : "",
    num(p.target_repetitions) !== null ? t("target_balls_n", { n: p.target_repetitions as number }, l) : "",
  ];
  return parts.filter(Boolean).join(" · ");
}

/** "Active on the Motor 3-DOF". */
export function planHeadText(p: Pick<Plan, "mode" | "device">, l: Lang = lang.get()): string {
  return t("plan_mode_on", { mode: modeText(p.mode, l), device: deviceText(p.device, l) }, l);
}

/** Plans numbered per patient in the order they were made ("Plan 2" is this patient's second plan). */
export function planNumbers(plans: (Pick<Plan, "id"> & { number?: number })[]): Map<number, number> {
  // the server's number (per patient, archived plans counted: a plan keeps its number); else by position
  const ids = plans.map((p) => Number(p.id)).sort((a, b) => a - b);
  const byId = new Map(plans.map((p) => [Number(p.id), p.number]));
  return new Map(ids.map((id, i) => [id, byId.get(id) || i + 1]));
}
