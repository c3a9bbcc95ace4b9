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
  min: number;
  max: number;
  step: number;
  default: number;
  /** log-scaled slider (gains that span decades) */
  log?: boolean;
  integer?: boolean;
  /** a one-line meaning, English and Chinese */
  help: { en: string; zh: string };
  /** shown first, as large sliders */
  primary?: boolean;
}

/** F_g is a vector at the hand (world frame, z up); F_g[2] is the seeds' F_gy (+ supports the arm). */
export const FG_AXES = ["x", "y", "z"] as const;
export const FG_RANGE = { min: -20, max: 20, step: 0.5, unit: "N" };

const ACTIVE: GainSpec[] = [
  { name: "K1", symbol: "K₁", unit: "N/m", min: 0, max: 2000, step: 10, default: 200, primary: true, help: { en: "stiffness pulling the hand back to the path", zh: "将手拉回路径的刚度" } },
  { name: "K2", symbol: "K₂", unit: "N·s/m", min: 0.1, max: 50, step: 0.1, default: 2, primary: true, help: { en: "damping: higher is heavier to move", zh: "阻尼：越大越难推动" } },
  { name: "sigma", symbol: "σ", unit: "", min: 0.001, max: 1, step: 0.001, default: 0.05, help: { en: "interaction-torque filter gain (low-pass)", zh: "交互力矩滤波增益（低通）" } },
  { name: "mu", symbol: "μ", unit: "", min: 0.01, max: 100, step: 0.01, default: 2, log: true, help: { en: "MFASMC weight of the pseudo-Jacobian update", zh: "MFASMC 伪雅可比更新权重" } },
  { name: "eta", symbol: "η", unit: "", min: 0.01, max: 2, step: 0.01, default: 1, help: { en: "MFASMC step of the pseudo-Jacobian estimate", zh: "MFASMC 伪雅可比估计步长" } },
  { name: "lambda", symbol: "λ", unit: "", min: 0.01, max: 100, step: 0.01, default: 2, log: true, help: { en: "MFASMC control-input weight", zh: "MFASMC 控制输入权重" } },
  { name: "rho", symbol: "ρ", unit: "", min: 0.01, max: 2, step: 0.01, default: 0.3, help: { en: "MFASMC step of the control law", zh: "MFASMC 控制律步长" } },
  { name: "q", symbol: "q", unit: "", min: 1, max: 5000, step: 1, default: 900, log: true, help: { en: "sliding-surface reaching gain", zh: "滑模趋近增益" } },
  { name: "epsilon", symbol: "ε", unit: "", min: 0, max: 100, step: 0.1, default: 10, help: { en: "switching gain of the sliding mode", zh: "滑模切换增益" } },
];

const PASSIVE_PID: GainSpec[] = [
  { name: "kp", symbol: "kP", unit: "V/deg", min: 0, max: 1, step: 0.0001, default: 0.001, primary: true, help: { en: "proportional gain", zh: "比例增益" } },
  { name: "ki", symbol: "kI", unit: "V/(deg·s)", min: 0, max: 5, step: 0.01, default: 0.2, primary: true, help: { en: "integral gain", zh: "积分增益" } },
  { name: "kd", symbol: "kD", unit: "V·s/deg", min: 0, max: 1, step: 0.0001, default: 0, help: { en: "derivative gain", zh: "微分增益" } },
];

const PASSIVE_DIMAP: GainSpec[] = [
  ...PASSIVE_PID,
  { name: "gamma", symbol: "γ", unit: "", min: 0, max: 0.01, step: 0.00001, default: 0.00016, help: { en: "adaptation rate of the hysteresis weights", zh: "迟滞权重自适应速率" } },
];

const RESISTANCE: GainSpec[] = [
  { name: "resistance_n", symbol: "F_r", unit: "N", min: 0, max: 40, step: 0.5, default: 5, primary: true, help: { en: "load against the direction of progress", zh: "与运动方向相反的阻力" } },
  ...ACTIVE,
];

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
  for (const g of gainsFor(mode, controller)) out[g.name] = g.default;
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

/** Checks a typed value; returns null when fine, else the range it must be in. */
export function checkGain(g: GainSpec, raw: string): { value: number } | { error: "number" | "range" } {
  const v = Number(raw.replace(",", ".").trim());
  if (raw.trim() === "" || !Number.isFinite(v)) return { error: "number" };
  if (v < g.min || v > g.max) return { error: "range" };
  if (g.integer && !Number.isInteger(v)) return { error: "number" };
  return { value: v };
}

/** The gains that differ between two parameter sets (what to PATCH). */
export function changedParams(before: Record<string, unknown>, after: Record<string, unknown>): Record<string, unknown> {
  const out: Record<string, unknown> = {};
  for (const [k, v] of Object.entries(after)) {
    if (JSON.stringify(before[k]) !== JSON.stringify(v)) out[k] = v;
  }
  return out;
}
