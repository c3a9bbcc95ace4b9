/**
 * The `[trajectory]` table of a plan or session (DESIGN section 4) as form fields: which numbers each kind
 * takes, their units and defaults. Cartesian kinds have a default path per device, so `kind` alone is valid.
 * Pure: no DOM, no fetch.
 */

export const JOINT_KINDS = ["decaying_sine", "sine", "triangle", "multisine", "hold"] as const;
export const CARTESIAN_KINDS = ["line", "arc", "figure8", "waypoints"] as const;
export const TRAJECTORY_KINDS = [...CARTESIAN_KINDS, ...JOINT_KINDS] as const;

export interface TrajField {
  key: string;
  unit: string;
  /** "number" or a comma-separated list of numbers */
  list?: boolean;
  min?: number;
  max?: number;
  placeholder: string;
}

const PERIODIC: TrajField[] = [
  { key: "frequency_hz", unit: "Hz", min: 0.001, max: 5, placeholder: "0.05" },
  { key: "amplitude_deg", unit: "°", min: 0, max: 90, placeholder: "15" },
  { key: "offset_deg", unit: "°", min: 0, max: 120, placeholder: "16" },
];

export const TRAJ_FIELDS: Record<string, TrajField[]> = {
  decaying_sine: [...PERIODIC, { key: "decay_s", unit: "s", min: 0.1, max: 10000, placeholder: "60" }],
  sine: PERIODIC,
  triangle: PERIODIC,
  multisine: [
    { key: "frequencies_hz", unit: "Hz", list: true, placeholder: "0.05, 0.1" },
    { key: "amplitudes_deg", unit: "°", list: true, placeholder: "10, 5" },
    { key: "offset_deg", unit: "°", min: 0, max: 120, placeholder: "16" },
  ],
  hold: [{ key: "angles_deg", unit: "°", list: true, placeholder: "10, 20, 30" }],
  line: [{ key: "speed_m_s", unit: "m/s", min: 0.001, max: 1, placeholder: "0.05" }],
  arc: [
    { key: "speed_m_s", unit: "m/s", min: 0.001, max: 1, placeholder: "0.05" },
    { key: "radius_m", unit: "m", min: 0.01, max: 1, placeholder: "" },
  ],
  figure8: [{ key: "speed_m_s", unit: "m/s", min: 0.001, max: 1, placeholder: "0.05" }],
  waypoints: [{ key: "speed_m_s", unit: "m/s", min: 0.001, max: 1, placeholder: "0.05" }],
};

export const TRAJ_LABELS: Record<string, { en: string; zh: string }> = {
  line: { en: "Straight reach (line)", zh: "直线伸够" },
  arc: { en: "Arc", zh: "圆弧" },
  figure8: { en: "Figure eight", zh: "8 字" },
  waypoints: { en: "Waypoints", zh: "路径点" },
  decaying_sine: { en: "Decaying sine (joints)", zh: "衰减正弦（关节）" },
  sine: { en: "Sine (joints)", zh: "正弦（关节）" },
  triangle: { en: "Triangle wave (joints)", zh: "三角波（关节）" },
  multisine: { en: "Multi-sine (joints)", zh: "多频正弦（关节）" },
  hold: { en: "Hold a posture (joints)", zh: "保持姿势（关节）" },
};

export const TRAJ_FIELD_LABELS: Record<string, { en: string; zh: string }> = {
  frequency_hz: { en: "Frequency", zh: "频率" },
  amplitude_deg: { en: "Amplitude", zh: "幅值" },
  offset_deg: { en: "Offset", zh: "偏置" },
  decay_s: { en: "Decay time constant", zh: "衰减时间常数" },
  frequencies_hz: { en: "Frequencies", zh: "各频率" },
  amplitudes_deg: { en: "Amplitudes", zh: "各幅值" },
  angles_deg: { en: "Joint angles", zh: "各关节角度" },
  speed_m_s: { en: "Speed of the reach", zh: "伸够速度" },
  radius_m: { en: "Radius", zh: "半径" },
};

export type TrajForm = Record<string, string>;

export function trajToForm(traj: Record<string, unknown> | null | undefined): TrajForm {
  const out: TrajForm = { kind: String(traj?.kind ?? "line") };
  for (const [k, v] of Object.entries(traj ?? {})) {
    if (k === "kind") continue;
    out[k] = Array.isArray(v) ? v.join(", ") : String(v);
  }
  return out;
}

/**
 * Form -> table. Only the fields of the chosen kind are kept; empty fields are left out (server default).
 * Returns the issues by field key (number/range).
 */
export function formToTraj(form: TrajForm): { trajectory: Record<string, unknown>; issues: Record<string, "number" | "range"> } {
  const kind = form.kind || "line";
  const trajectory: Record<string, unknown> = { kind };
  const issues: Record<string, "number" | "range"> = {};
  for (const f of TRAJ_FIELDS[kind] ?? []) {
    const raw = (form[f.key] ?? "").trim();
    if (!raw) continue;
    if (f.list) {
      const parts = raw.split(/[,，\s]+/).filter(Boolean).map((s) => Number(s));
      if (!parts.length || parts.some((n) => !Number.isFinite(n))) issues[f.key] = "number";
      else trajectory[f.key] = parts;
    } else {
      const n = Number(raw.replace(",", "."));
      if (!Number.isFinite(n)) issues[f.key] = "number";
      else if ((f.min !== undefined && n < f.min) || (f.max !== undefined && n > f.max)) issues[f.key] = "range";
      else trajectory[f.key] = n;
    }
  }
  return { trajectory, issues };
}
