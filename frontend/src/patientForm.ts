/**
 * The patient record form as data: which fields, their units and valid ranges, conversion between the API's
 * values and the form's strings, and the checks done before sending (the server checks again; its 422 issues
 * are shown on the same fields). Pure: no DOM, no fetch.
 */
import type { FieldRange, Patient, PatientWrite } from "./api";
import type { Key } from "./i18n";

export type FieldKind = "text" | "date" | "number" | "select" | "textarea";

export interface FieldSpec {
  name: keyof PatientWrite & string;
  label: Key;
  kind: FieldKind;
  unit?: string;
  required?: boolean;
  /** what the API accepts (replaced by the server's own numbers from /openapi.json when it publishes them) */
  range?: FieldRange;
  /** what the exoskeleton can be adjusted to (seed 000: shoulder L1 175-250 mm, upper arm L2 290-350 mm) */
  exoRange?: { min: number; max: number };
  choices?: { value: string; label: Key }[];
  step?: number;
  group: "identity" | "measurements" | "clinical";
}

export const PATIENT_FIELDS: FieldSpec[] = [
  { name: "name", label: "f_name", kind: "text", required: true, range: { maxLength: 200 }, group: "identity" },
  { name: "record_number", label: "f_record_number", kind: "text", required: true, range: { maxLength: 64 }, group: "identity" },
  { name: "birth_date", label: "f_birth_date", kind: "date", group: "identity" },
  {
    name: "sex",
    label: "f_sex",
    kind: "select",
    group: "identity",
    choices: [
      { value: "female", label: "sex_female" },
      { value: "male", label: "sex_male" },
      { value: "other", label: "sex_other" },
      { value: "unknown", label: "sex_unknown" },
    ],
  },
  {
    name: "affected_side",
    label: "f_affected_side",
    kind: "select",
    group: "clinical",
    choices: [
      { value: "left", label: "side_left" },
      { value: "right", label: "side_right" },
      { value: "both", label: "side_both" },
    ],
  },
  { name: "diagnosis", label: "f_diagnosis", kind: "textarea", group: "clinical" },
  { name: "body_mass_kg", label: "f_body_mass_kg", kind: "number", unit: "kg", step: 0.1, range: { min: 20, max: 250 }, group: "measurements" },
  {
    name: "upper_arm_length_mm",
    label: "f_upper_arm_length_mm",
    kind: "number",
    unit: "mm",
    step: 1,
    range: { min: 150, max: 500 },
    exoRange: { min: 290, max: 350 },
    group: "measurements",
  },
  { name: "forearm_length_mm", label: "f_forearm_length_mm", kind: "number", unit: "mm", step: 1, range: { min: 150, max: 500 }, group: "measurements" },
  {
    name: "shoulder_width_mm",
    label: "f_shoulder_width_mm",
    kind: "number",
    unit: "mm",
    step: 1,
    range: { min: 175, max: 250 },
    exoRange: { min: 175, max: 250 },
    group: "measurements",
  },
  { name: "chest_depth_mm", label: "f_chest_depth_mm", kind: "number", unit: "mm", step: 1, range: { min: 100, max: 500 }, group: "measurements" },
  { name: "notes", label: "f_notes", kind: "textarea", group: "clinical" },
];

/** Replaces the fallback ranges with the server's (from `rangesFromSchema(openapi, "PatientCreate")`). */
export function withServerRanges(fields: FieldSpec[], server: Record<string, FieldRange>): FieldSpec[] {
  return fields
    .filter((f) => Object.keys(server).length === 0 || f.name in server)
    .map((f) => {
      const s = server[f.name];
      if (!s) return f;
      const range: FieldRange = { ...f.range, ...s };
      const choices = s.choices && f.choices ? f.choices.filter((c) => s.choices!.includes(c.value)) : f.choices;
      return { ...f, range, choices };
    });
}

export type FormValues = Record<string, string>;

/** API record -> form strings (null -> ""). */
export function toForm(p: Partial<Patient> | null, fields: FieldSpec[] = PATIENT_FIELDS): FormValues {
  const out: FormValues = {};
  for (const f of fields) {
    const v = p ? (p as Record<string, unknown>)[f.name] : null;
    out[f.name] = v === null || v === undefined ? "" : f.kind === "date" ? String(v).slice(0, 10) : String(v);
  }
  return out;
}

/** A problem found before sending: same shape as the server's so one display serves both. */
export interface LocalIssue {
  field: string;
  type: "missing" | "number" | "too_long" | "out_of_range" | "date" | "future";
  range?: FieldRange;
  unit?: string;
}

export interface FormResult {
  payload: PatientWrite;
  issues: LocalIssue[];
}

/**
 * Form strings -> the JSON to send. With `original`, only changed fields are sent (PATCH); cleared optional
 * fields are sent as null. Numbers are parsed with "." or "," as the decimal mark.
 */
export function fromForm(values: FormValues, original: Partial<Patient> | null = null, fields: FieldSpec[] = PATIENT_FIELDS, today: Date = new Date()): FormResult {
  const payload: Record<string, unknown> = {};
  const issues: LocalIssue[] = [];
  const before = original ? toForm(original, fields) : null;
  for (const f of fields) {
    const raw = (values[f.name] ?? "").trim();
    if (before && before[f.name] === raw) continue;
    if (raw === "") {
      if (f.required) issues.push({ field: f.name, type: "missing" });
      else if (before) payload[f.name] = null;
      continue;
    }
    if (f.kind === "number") {
      const n = Number(raw.replace(",", "."));
      if (!Number.isFinite(n)) {
        issues.push({ field: f.name, type: "number" });
        continue;
      }
      const r = f.range;
      if (r && ((r.min !== undefined && (r.exclusiveMin ? n <= r.min : n < r.min)) || (r.max !== undefined && (r.exclusiveMax ? n >= r.max : n > r.max)))) {
        issues.push({ field: f.name, type: "out_of_range", range: r, unit: f.unit });
        continue;
      }
      payload[f.name] = n;
    } else if (f.kind === "date") {
      if (!/^\d{4}-\d{2}-\d{2}$/.test(raw) || isNaN(Date.parse(raw))) {
        issues.push({ field: f.name, type: "date" });
        continue;
      }
      const todayStr = `${today.getFullYear()}-${String(today.getMonth() + 1).padStart(2, "0")}-${String(today.getDate()).padStart(2, "0")}`;
      if (raw > todayStr) {
        issues.push({ field: f.name, type: "future" });
        continue;
      }
      payload[f.name] = raw;
    } else {
      if (f.range?.maxLength !== undefined && raw.length > f.range.maxLength) {
        issues.push({ field: f.name, type: "too_long", range: f.range });
        continue;
      }
      payload[f.name] = raw;
    }
  }
  return { payload: payload as PatientWrite, issues };
}

/** Is the value outside what the exoskeleton can be adjusted to (a warning, not an error)? */
export function outsideExoRange(f: FieldSpec, value: string): boolean {
  if (!f.exoRange || value.trim() === "") return false;
  const n = Number(value.replace(",", "."));
  return Number.isFinite(n) && (n < f.exoRange.min || n > f.exoRange.max);
}

export function isDirty(values: FormValues, original: Partial<Patient> | null, fields: FieldSpec[] = PATIENT_FIELDS): boolean {
  const before = toForm(original, fields);
  return fields.some((f) => (values[f.name] ?? "").trim() !== before[f.name]);
}
