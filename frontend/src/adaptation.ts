/**
 * Assist-as-needed as the therapist sets it: the `[adaptation]` table of a plan or session (DESIGN section 6,
 * `controllers.adaptation` on the server) and the game's time per ball it needs, kept as form strings; the
 * defaults of a key left empty are the server's (GET /meta `adaptation_defaults`). The server checks the table
 * again and answers 422 naming the key. No DOM, no fetch.
 */
import { metaNow } from "./meta";
import { lang, t, trimNum, type Lang } from "./i18n";
import type { Meta } from "./api";

export interface AanForm {
  on: boolean;
  support: boolean;
  k1: boolean;
  /** the success band in % */
  lo: string;
  hi: string;
  window: string;
  sMin: string;
  sMax: string;
  kMin: string;
  kMax: string;
  rate: string;
  /** game.ball_timeout_s */
  ballTime: string;
}

type Table = Record<string, unknown>;

/** The server's value of a key left out. */
export function aanDefault(key: string, m: Meta | null = metaNow()): unknown {
  return (m?.adaptation_defaults as Table | undefined)?.[key];
}

/** A number as the form shows it ("" when there is none); a share (0-1) in %. */
export const num = (v: unknown): string => (typeof v === "number" && Number.isFinite(v) ? trimNum(v) : "");
export const pct = (v: unknown): string => (typeof v === "number" && Number.isFinite(v) ? trimNum(Math.round(v * 1000) / 10) : "");

export type AanIssue = "number" | "pick" | "missing";

/** An issue `aanFromForm` found, in words. */
export function aanIssueText(issue: AanIssue, l: Lang = lang.get()): string {
  return t(issue === "number" ? "v_number" : issue === "pick" ? "aan_pick_one" : "v_missing", undefined, l);
}

/** A plan's or session's tables as the form. */
export function aanToForm(adaptation: Table | null | undefined, game: Table | null | undefined): AanForm {
  const a = adaptation ?? {};
  const band = Array.isArray(a.target_success) ? a.target_success : [];
  const adapt = Array.isArray(a.adapt) ? a.adapt : typeof a.adapt === "string" ? [a.adapt] : ((aanDefault("adapt") as string[] | undefined) ?? ["support"]);
  return {
    on: !!adaptation,
    support: adapt.includes("support"),
    k1: adapt.includes("K1"),
    lo: pct(band[0]),
    hi: pct(band[1]),
    window: num(a.window_balls),
    sMin: num(a.support_pct_min),
    sMax: num(a.support_pct_max),
    kMin: num(a.K1_min),
    kMax: num(a.K1_max),
    rate: num(a.max_rate_per_min),
    ballTime: num(game?.ball_timeout_s),
  };
}

/** The form as `{adaptation, game}` to send, with the issues found before sending (by field: `adaptation`,
 * `adaptation.target_success`, `game.ball_timeout_s`, ...). Empty fields are left out (the server's default). */
export function aanFromForm(f: AanForm, gameBefore: Table | null | undefined): { adaptation: Table | null; game: Table; issues: Record<string, AanIssue> } {
  const issues: Record<string, AanIssue> = {};
  const game: Table = { ...(gameBefore ?? {}) };
  const read = (raw: string, field: string): number | undefined => {
    const s = raw.trim().replace(",", ".");
    if (!s) return undefined;
    const v = Number(s);
    if (!Number.isFinite(v)) {
      issues[field] = "number";
      return undefined;
    }
    return v;
  };
  const bt = read(f.ballTime, "game.ball_timeout_s");
  if (bt !== undefined) game.ball_timeout_s = bt;
  else if (!f.ballTime.trim()) delete game.ball_timeout_s;
  if (!f.on) return { adaptation: null, game, issues };
  const a: Table = {};
  const adapt = [...(f.support ? ["support"] : []), ...(f.k1 ? ["K1"] : [])];
  if (!adapt.length) issues.adaptation = "pick";
  a.adapt = adapt;
  const lo = read(f.lo, "adaptation.target_success");
  const hi = read(f.hi, "adaptation.target_success");
  if (lo !== undefined || hi !== undefined) {
    const band = (aanDefault("target_success") as number[] | undefined) ?? [];
    a.target_success = [lo !== undefined ? lo / 100 : band[0], hi !== undefined ? hi / 100 : band[1]];
  }
  const fields: [keyof AanForm, string][] = [["window", "window_balls"], ["sMin", "support_pct_min"], ["sMax", "support_pct_max"], ["kMin", "K1_min"], ["kMax", "K1_max"], ["rate", "max_rate_per_min"]];
  for (const [k, key] of fields) {
    const v = read(f[k] as string, `adaptation.${key}`);
    if (v !== undefined) a[key] = v;
  }
  if (bt === undefined && !f.ballTime.trim()) issues["game.ball_timeout_s"] = "missing";
  return { adaptation: a, game, issues };
}

/** "Assist-as-needed: support 0–60 %, guidance K₁ 0–600 N/m; success band 70–85 % over 10 balls; 8 s per ball";
 * null without adaptation. Keys left out read as the server's defaults. */
export function aanText(adaptation: Table | null | undefined, game: Table | null | undefined, l: Lang): string | null {
  if (!adaptation) return null;
  const get = (k: string) => (k in adaptation ? adaptation[k] : aanDefault(k));
  const adapt = (Array.isArray(get("adapt")) ? get("adapt") : [get("adapt")]) as string[];
  const what: string[] = [];
  if (adapt.includes("support")) what.push(t("aan_summary_support", { a: num(get("support_pct_min")), b: num(get("support_pct_max")) }, l));
  if (adapt.includes("K1")) what.push(t("aan_summary_k1", { a: num(get("K1_min")), b: num(get("K1_max")) }, l));
  const band = (get("target_success") as number[] | undefined) ?? [];
  return t("aan_summary", { what: what.join(", "), lo: pct(band[0]), hi: pct(band[1]), n: num(get("window_balls")), t: num(game?.ball_timeout_s) || "—" }, l);
}
