/**
 * The gains of each training mode as the therapist tunes them. Two kinds of numbers meet here:
 *
 * - from the server (`GET /api/v1/meta`, meta.ts): each parameter's unit, its valid range (what the control
 *   law accepts; the server checks it again and answers 422 naming the parameter) and its default for the
 *   device, mode and controller;
 * - kept here, as clinical choices: which gains a mode's panel shows, their symbols, plain-words help, and the
 *   sliders' WORKING ranges (`min`/`max`, the span a therapist normally uses, narrower than the valid range:
 *   a typed value beyond the slider's span up to the valid range still goes through).
 *
 * Before the server's document is in, `validMin`/`validMax` are unset and `checkGain` holds typed values to the
 * working range (stricter, never looser). Reads meta.ts's cache; no DOM, no fetch of its own.
 */
import type { Meta } from "./api";
import { defaultsFor, metaNow, paramMeta } from "./meta";

export interface GainSpec {
  /** the seeds' symbol as the API names it */
  name: string;
  /** shown symbol, e.g. "K₁" */
  symbol: string;
  unit: string;
  /** the slider's working range (what a therapist normally uses): a clinical choice, not the valid range */
  min: number;
  max: number;
  step: number;
  /** the device's default for the mode (the server's), or the working range's low end when unknown */
  default: number;
  /** what the control law accepts (the server's `min`/`max`); unset before GET /meta answered */
  validMin?: number;
  validMax?: number;
  /** bounds themselves excluded (e.g. K2 > 0) */
  validMinOpen?: boolean;
  validMaxOpen?: boolean;
  /** log-scaled slider (gains that span decades) */
  log?: boolean;
  integer?: boolean;
  /** one value per joint (the API takes a list) */
  perJoint?: boolean;
  /** a one-line meaning, English and Chinese */
  help: { en: string; zh: string };
  /** shown first, as large sliders */
  primary?: boolean;
}

/** A gain as the panel shows it: the clinical working range of its slider, its symbol and help. */
type Slider = Omit<GainSpec, "unit" | "default" | "validMin" | "validMax" | "validMinOpen" | "validMaxOpen" | "perJoint" | "integer">;

/** F_g is a vector at the hand (world frame, z up); F_g[2] is the seeds' F_gy (+ supports the arm). The
 * slider's working range is +-20 N; the valid range is the server's (GET /meta `F_g`). */
export const FG_AXES = ["x", "y", "z"] as const;
export const FG_RANGE = {
  min: -20,
  max: 20,
  step: 0.5,
  unit: "N",
  get validMin(): number {
    return paramMeta("F_g")?.min ?? this.min;
  },
  get validMax(): number {
    return paramMeta("F_g")?.max ?? this.max;
  },
};

// the working ranges: what a therapist normally uses (clinical choices, narrower than the valid ranges)
const ACTIVE_SLIDERS: Slider[] = [
  { name: "K1", symbol: "K₁", min: 0, max: 2000, step: 10, primary: true, help: { en: "stiffness pulling the hand back to the path", zh: "将手拉回路径的刚度" } },
  { name: "K2", symbol: "K₂", min: 0.1, max: 50, step: 0.1, primary: true, help: { en: "damping: higher is heavier to move", zh: "阻尼：越大越难推动" } },
  { name: "sigma", symbol: "σ", min: 0.001, max: 1, step: 0.001, help: { en: "interaction-torque filter gain (low-pass)", zh: "交互力矩滤波增益（低通）" } },
  { name: "mu", symbol: "μ", min: 0.01, max: 100, step: 0.01, log: true, help: { en: "MFASMC weight of the pseudo-Jacobian update", zh: "MFASMC 伪雅可比更新权重" } },
  { name: "eta", symbol: "η", min: 0.01, max: 2, step: 0.01, help: { en: "MFASMC step of the pseudo-Jacobian estimate", zh: "MFASMC 伪雅可比估计步长" } },
  { name: "lambda", symbol: "λ", min: 0.01, max: 100, step: 0.01, log: true, help: { en: "MFASMC control-input weight", zh: "MFASMC 控制输入权重" } },
  { name: "rho", symbol: "ρ", min: 0.01, max: 1, step: 0.01, help: { en: "MFASMC step of the control law", zh: "MFASMC 控制律步长" } },
  { name: "q", symbol: "q", min: 1, max: 999, step: 1, log: true, help: { en: "sliding-surface reaching rate (below 1/T)", zh: "滑模趋近速率（小于 1/T）" } },
  { name: "epsilon", symbol: "ε", min: 0, max: 50, step: 0.1, help: { en: "switching gain of the sliding mode (above (2 − qT)δ/T, 55 at the defaults, the sliding mode chatters)", zh: "滑模切换增益（超过 (2 − qT)δ/T，默认值下为 55，滑模会抖振）" } },
  { name: "Gamma", symbol: "Γ", min: 0.1, max: 200, step: 0.1, help: { en: "sliding-mode weight of each joint", zh: "各关节滑模权重" } },
];

const PID_HELP = {
  kp: { en: "proportional gain", zh: "比例增益" },
  ki: { en: "integral gain", zh: "积分增益" },
  kd: { en: "derivative gain", zh: "微分增益" },
};

/** PID: one number for all joints (pam3, seed 000 gains per degree of error, valve volts) or one per joint (motors). */
const PID_SLIDERS: Slider[] = [
  { name: "kp", symbol: "kP", min: 0, max: 0.01, step: 0.0001, primary: true, help: PID_HELP.kp },
  { name: "ki", symbol: "kI", min: 0, max: 1, step: 0.01, primary: true, help: PID_HELP.ki },
  { name: "kd", symbol: "kD", min: 0, max: 0.01, step: 0.0001, help: PID_HELP.kd },
];

const DIMAP_SLIDERS: Slider[] = [
  { name: "gamma", symbol: "γ", min: 0, max: 0.002, step: 0.00001, primary: true, help: { en: "adaptation rate of the hysteresis weights", zh: "迟滞权重自适应速率" } },
  { name: "eps", symbol: "ε", min: 0, max: 0.01, step: 0.00001, help: { en: "projection threshold", zh: "投影阈值" } },
];

const RESISTANCE_SLIDERS: Slider[] = [
  { name: "resistance_n", symbol: "F_r", min: 0, max: 40, step: 0.5, primary: true, help: { en: "load against the direction of progress", zh: "与运动方向相反的阻力" } },
  ...ACTIVE_SLIDERS,
];

/** The seeds' settings a panel has no slider for, in words: shown read-only ("fixed for this session") and in
 * parameter-change events, never as their API keys. Their units are the server's (GET /meta). */
export const FIXED_PARAM_LABELS: Record<string, { en: string; zh: string }> = {
  bumpless_s: { en: "blend time of a change", zh: "参数切换过渡时间" },
  limit_margin_deg: { en: "stop margin inside the joint limits", zh: "关节限位内的停止余量" },
  qdot_max: { en: "joint-speed cap", zh: "关节速度上限" },
  tau_deadband_nm: { en: "interaction-torque noise floor", zh: "交互力矩噪声阈值" },
  d_filter_s: { en: "derivative filter time", zh: "微分滤波时间" },
  n_operators: { en: "hysteresis operators", zh: "迟滞算子数" },
  w0: { en: "initial hysteresis weights", zh: "迟滞初始权重" },
  delta: { en: "sliding-mode boundary layer", zh: "滑模边界层" },
  phi1_0: { en: "initial pseudo-gradient", zh: "初始伪梯度" },
  phi2_0: { en: "initial input pseudo-gradient", zh: "输入伪梯度初值" },
  phi2_min: { en: "input pseudo-gradient floor", zh: "输入伪梯度下限" },
  error_unit: { en: "PID error unit", zh: "PID 误差单位" },
};

/** A fixed setting's value in words: `error_unit` as the unit's name, numbers with the server's unit. */
export function fixedParamText(name: string, value: unknown, l: "en" | "zh"): string {
  const label = FIXED_PARAM_LABELS[name]?.[l] ?? name;
  if (name === "error_unit") return `${label} ${value === "rad" ? (l === "zh" ? "弧度" : "radians") : l === "zh" ? "度" : "degrees"}`;
  const u = paramMeta(name)?.unit;
  const unit = u && !u.includes(" or ") ? unitText(u) : "";
  const num = (x: unknown) => (typeof x === "number" ? String(Number(x.toPrecision(6))) : String(x));
  const v = Array.isArray(value) ? `(${value.map(num).join(", ")})` : num(value);
  return `${label} ${v}${unit ? `\u2009${unit}` : ""}`;
}

/** The server's unit in the way the app writes it: "N s/m" -> "N·s/m", "1" -> "". */
export function unitText(unit: string | undefined): string {
  if (!unit || unit === "1") return "";
  return unit.replace(/(\S) (?=\S)/g, (_m, a: string) => `${a}·`);
}

function withServer(s: Slider, mode: string, controller: string | null | undefined, device: string | null | undefined, m: Meta | null): GainSpec {
  const p = paramMeta(s.name, m);
  const d = defaultsFor(mode, controller, device, m)[s.name];
  const def = typeof d === "number" ? d : Array.isArray(d) && typeof d[0] === "number" ? (d[0] as number) : s.min;
  return {
    ...s,
    unit: p && !p.unit.includes(" or ") ? unitText(p.unit) : "",
    default: def,
    ...(p ? { validMin: p.min, validMax: p.max, validMinOpen: p.min_open, validMaxOpen: p.max_open } : {}),
    perJoint: p ? p.shape === "per_joint" && (s.name === "Gamma" || Array.isArray(d)) : s.name === "Gamma",
    integer: p?.shape === "integer" || undefined,
  };
}

/** The gains of a mode's panel, with the server's units, valid ranges and defaults (for `device`, or the first
 * device that runs the mode). */
export function gainsFor(mode: string, controller?: string | null, device?: string | null, m: Meta | null = metaNow()): GainSpec[] {
  const sliders = mode === "passive" ? (controller === "dim_ap" ? DIMAP_SLIDERS : PID_SLIDERS) : mode === "resistance" ? RESISTANCE_SLIDERS : ACTIVE_SLIDERS;
  return sliders.map((s) => withServer(s, mode, controller, device, m));
}

/** Unit of the PID gains from the mode's `error_unit` and the actuator (V for valves, N·m for motors). */
export function pidUnit(name: string, errorUnit: string, actuatorUnit: string): string {
  const e = errorUnit === "rad" ? "rad" : "deg";
  if (name === "kp") return `${actuatorUnit}/${e}`;
  if (name === "ki") return `${actuatorUnit}/(${e}·s)`;
  if (name === "kd") return `${actuatorUnit}·s/${e}`;
  return "";
}


/** Modes with the admittance law take F_g (the server's defaults of the mode carry it; before they are in:
 * the modes that are not the passive tracking). */
export function hasFg(mode: string, m: Meta | null = metaNow()): boolean {
  if (!m) return mode !== "passive";
  return "F_g" in defaultsFor(mode, null, null, m);
}

/** The panel's scalar gains and F_g at the server's defaults. */
export function defaultParams(mode: string, controller?: string | null, device?: string | null, m: Meta | null = metaNow()): Record<string, number | number[]> {
  const out: Record<string, number | number[]> = {};
  const d = defaultsFor(mode, controller, device, m);
  for (const g of gainsFor(mode, controller, device, m)) if (!g.perJoint && typeof d[g.name] === "number") out[g.name] = d[g.name] as number;
  if (hasFg(mode, m)) out.F_g = Array.isArray(d.F_g) ? (d.F_g as number[]) : [0, 0, 0];
  return out;
}

/** Server-published ranges ({name: [min, max]} or {name: {min, max}}) replace the built-in ones. */
export function mergeRanges(specs: GainSpec[], server: unknown): GainSpec[] {
  if (!server || typeof server !== "object") return specs;
  const s = server as Record<string, unknown>;
  return specs.map((g) => {
    const r = s[g.name];
    let min: number | undefined;
    let max: number | undefined;
    if (Array.isArray(r) && r.length >= 2) [min, max] = r as number[];
    else if (r && typeof r === "object") ({ min, max } = r as { min?: number; max?: number });
    const ok = (v: unknown): v is number => typeof v === "number" && Number.isFinite(v);
    return { ...g, min: ok(min) ? min : g.min, max: ok(max) ? max : g.max };
  });
}

/** Slider position (0..1000) <-> value, linear or logarithmic. */
export const SLIDER_STEPS = 1000;
export function toSlider(g: GainSpec, v: number): number {
  const x = Math.min(g.max, Math.max(g.min, v));
  if (g.log && g.min > 0) return Math.round((Math.log(x / g.min) / Math.log(g.max / g.min)) * SLIDER_STEPS);
  return Math.round(((x - g.min) / (g.max - g.min)) * SLIDER_STEPS);
}
export function fromSlider(g: GainSpec, pos: number): number {
  const u = Math.min(SLIDER_STEPS, Math.max(0, pos)) / SLIDER_STEPS;
  const v = g.log && g.min > 0 ? g.min * Math.pow(g.max / g.min, u) : g.min + u * (g.max - g.min);
  return roundTo(v, g.integer ? 1 : g.step);
}
export function roundTo(v: number, step: number): number {
  if (!step) return v;
  const decimals = Math.max(0, -Math.floor(Math.log10(step)));
  return Number((Math.round(v / step) * step).toFixed(decimals));
}

/** Checks a typed value against what the controller accepts (the slider range is only the usual span). */
export function checkGain(g: GainSpec, raw: string): { value: number } | { error: "number" | "range" } {
  const v = Number(raw.replace(",", ".").trim());
  if (raw.trim() === "" || !Number.isFinite(v)) return { error: "number" };
  const lo = g.validMin ?? g.min;
  const hi = g.validMax ?? g.max;
  if ((g.validMinOpen ? v <= lo : v < lo) || (g.validMaxOpen ? v >= hi : v > hi)) return { error: "range" };
  if (g.integer && !Number.isInteger(v)) return { error: "number" };
  return { value: v };
}

/** "0 < K₂ ≤ 10000" style text of the valid range. */
export function validRangeText(g: GainSpec): string {
  const lo = g.validMin ?? g.min;
  const hi = g.validMax ?? g.max;
  const f = (x: number) => String(x).replace("-", "\u2212");
  return `${f(lo)} ${g.validMinOpen ? "<" : "≤"} ${g.symbol} ${g.validMaxOpen ? "<" : "≤"} ${f(hi)}`;
}

/** The gains that differ between two parameter sets (what to PATCH). */
export function changedParams(before: Record<string, unknown>, after: Record<string, unknown>): Record<string, unknown> {
  const out: Record<string, unknown> = {};
  for (const [k, v] of Object.entries(after)) {
    if (JSON.stringify(before[k]) !== JSON.stringify(v)) out[k] = v;
  }
  return out;
}
