/**
 * The gains of each training mode as the therapist tunes them: the seeds' symbols (DESIGN section 4
 * `[params]`), units, valid ranges, slider steps and the seeds' default values. The server validates again
 * and answers 422 naming the parameter and its range; when it publishes its own ranges (the session's
 * `param_ranges`), `mergeRanges` puts them in place of these.
 *
 * Pure: no DOM, no fetch.
 */

export interface GainSpec {
  /** the seeds' symbol as the API names it */
  name: string;
  /** shown symbol, e.g. "K₁" */
  symbol: string;
  unit: string;
  /** the slider's working range (what a therapist normally uses) */
  min: number;
  max: number;
  step: number;
  default: number;
  /** what the controller accepts (controllers/*.py); typed values outside the slider range up to these go through */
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

/** F_g is a vector at the hand (world frame, z up); F_g[2] is the seeds' F_gy (+ supports the arm). */
export const FG_AXES = ["x", "y", "z"] as const;
export const FG_RANGE = { min: -20, max: 20, step: 0.5, unit: "N", validMin: -100, validMax: 100 };

// valid ranges as controllers/admittance.py, mfa_filter.py, mfasmc.py (T = 1 ms), modes.py, pid.py, dim_ap.py check them
const ACTIVE: GainSpec[] = [
  { name: "K1", symbol: "K₁", unit: "N/m", min: 0, max: 2000, step: 10, default: 800, validMin: 0, validMax: 1e5, primary: true, help: { en: "stiffness pulling the hand back to the path", zh: "将手拉回路径的刚度" } },
  { name: "K2", symbol: "K₂", unit: "N·s/m", min: 0.1, max: 50, step: 0.1, default: 2, validMin: 0, validMax: 1e4, validMinOpen: true, primary: true, help: { en: "damping: higher is heavier to move", zh: "阻尼：越大越难推动" } },
  { name: "sigma", symbol: "σ", unit: "", min: 0.001, max: 1, step: 0.001, default: 0.05, validMin: 0, validMax: 1, validMinOpen: true, help: { en: "interaction-torque filter gain (low-pass)", zh: "交互力矩滤波增益（低通）" } },
  { name: "mu", symbol: "μ", unit: "", min: 0.01, max: 100, step: 0.01, default: 2, validMin: 0, validMax: 1e6, validMinOpen: true, log: true, help: { en: "MFASMC weight of the pseudo-Jacobian update", zh: "MFASMC 伪雅可比更新权重" } },
  { name: "eta", symbol: "η", unit: "", min: 0.01, max: 2, step: 0.01, default: 1, validMin: 0, validMax: 2, validMinOpen: true, help: { en: "MFASMC step of the pseudo-Jacobian estimate", zh: "MFASMC 伪雅可比估计步长" } },
  { name: "lambda", symbol: "λ", unit: "", min: 0.01, max: 100, step: 0.01, default: 2, validMin: 0, validMax: 1e6, validMinOpen: true, log: true, help: { en: "MFASMC control-input weight", zh: "MFASMC 控制输入权重" } },
  { name: "rho", symbol: "ρ", unit: "", min: 0.01, max: 1, step: 0.01, default: 0.3, validMin: 0, validMax: 1, validMinOpen: true, help: { en: "MFASMC step of the control law", zh: "MFASMC 控制律步长" } },
  { name: "q", symbol: "q", unit: "1/s", min: 1, max: 999, step: 1, default: 900, validMin: 0, validMax: 1000, validMinOpen: true, validMaxOpen: true, log: true, help: { en: "sliding-surface reaching rate (below 1/T)", zh: "滑模趋近速率（小于 1/T）" } },
  { name: "epsilon", symbol: "ε", unit: "", min: 0, max: 50, step: 0.1, default: 10, validMin: 0, validMax: 50, help: { en: "switching gain of the sliding mode (above (2 − qT)δ/T, 55 at the defaults, the sliding mode chatters)", zh: "滑模切换增益（超过 (2 − qT)δ/T，默认值下为 55，滑模会抖振）" } },
  { name: "Gamma", symbol: "Γ", unit: "", min: 0.1, max: 200, step: 0.1, default: 1, validMin: 0, validMax: 1e4, validMinOpen: true, perJoint: true, help: { en: "sliding-mode weight of each joint", zh: "各关节滑模权重" } },
];

const PID_HELP = {
  kp: { en: "proportional gain", zh: "比例增益" },
  ki: { en: "integral gain", zh: "积分增益" },
  kd: { en: "derivative gain", zh: "微分增益" },
};

/** PID: one number for all joints (pam3, seed 000 gains per degree of error, valve volts) or one per joint (motors). */
const PASSIVE_PID: GainSpec[] = [
  { name: "kp", symbol: "kP", unit: "", min: 0, max: 0.01, step: 0.0001, default: 0.001, validMin: 0, validMax: 1e6, primary: true, help: PID_HELP.kp },
  { name: "ki", symbol: "kI", unit: "", min: 0, max: 1, step: 0.01, default: 0.2, validMin: 0, validMax: 1e6, primary: true, help: PID_HELP.ki },
  { name: "kd", symbol: "kD", unit: "", min: 0, max: 0.01, step: 0.0001, default: 0, validMin: 0, validMax: 1e6, help: PID_HELP.kd },
];

const PASSIVE_DIMAP: GainSpec[] = [
  { name: "gamma", symbol: "γ", unit: "", min: 0, max: 0.002, step: 0.00001, default: 0.00016, validMin: 0, validMax: 2, validMinOpen: true, validMaxOpen: true, primary: true, help: { en: "adaptation rate of the hysteresis weights", zh: "迟滞权重自适应速率" } },
  { name: "eps", symbol: "ε", unit: "", min: 0, max: 0.01, step: 0.00001, default: 0.0001, validMin: 0, validMax: 1000, validMinOpen: true, help: { en: "projection threshold", zh: "投影阈值" } },
];

const RESISTANCE: GainSpec[] = [
  { name: "resistance_n", symbol: "F_r", unit: "N", min: 0, max: 40, step: 0.5, default: 5, validMin: 0, validMax: 100, primary: true, help: { en: "load against the direction of progress", zh: "与运动方向相反的阻力" } },
  ...ACTIVE,
];

/** Unit of the PID gains from the mode's `error_unit` and the actuator (V for valves, N·m for motors). */
export function pidUnit(name: string, errorUnit: string, actuatorUnit: string): string {
  const e = errorUnit === "rad" ? "rad" : "deg";
  if (name === "kp") return `${actuatorUnit}/${e}`;
  if (name === "ki") return `${actuatorUnit}/(${e}·s)`;
  if (name === "kd") return `${actuatorUnit}·s/${e}`;
  return "";
}

export function gainsFor(mode: string, controller?: string | null): GainSpec[] {
  if (mode === "passive") return controller === "dim_ap" ? PASSIVE_DIMAP : PASSIVE_PID;
  if (mode === "resistance") return RESISTANCE;
  return ACTIVE;
}

/** Modes with the admittance law take F_g. */
export function hasFg(mode: string): boolean {
  return mode === "active" || mode === "resistance";
}

export function defaultParams(mode: string, controller?: string | null): Record<string, number | number[]> {
  const out: Record<string, number | number[]> = {};
  for (const g of gainsFor(mode, controller)) if (!g.perJoint) out[g.name] = g.default;
  if (hasFg(mode)) out.F_g = [0, 0, 0];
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
