import { describe, expect, it } from "vitest";
import { fromForm, isDirty, outsideExoRange, PATIENT_FIELDS, toForm, withServerRanges } from "../patientForm";

const today = new Date(2026, 0, 10);

describe("patient form", () => {
  it("sends numbers as numbers, accepts a decimal comma, and leaves empty optional fields out of a create", () => {
    const v = toForm(null);
    Object.assign(v, { name: "  Wang Li ", record_number: "R-1", body_mass_kg: "72,5", upper_arm_length_mm: "310" });
    const { payload, issues } = fromForm(v, null, PATIENT_FIELDS, today);
    expect(issues).toEqual([]);
    expect(payload).toEqual({ name: "Wang Li", record_number: "R-1", body_mass_kg: 72.5, upper_arm_length_mm: 310 });
  });

  it("flags missing required fields, out-of-range numbers and future birth dates before sending", () => {
    const v = { ...toForm(null), name: "", record_number: "R", upper_arm_length_mm: "600", birth_date: "2026-02-01", body_mass_kg: "abc" };
    const { issues } = fromForm(v, null, PATIENT_FIELDS, today);
    const byField = Object.fromEntries(issues.map((i) => [i.field, i.type]));
    expect(byField).toEqual({ name: "missing", upper_arm_length_mm: "out_of_range", birth_date: "future", body_mass_kg: "number" });
  });

  it("PATCHes only what changed and clears with null", () => {
    const original = { name: "A", record_number: "R", body_mass_kg: 70, notes: "x", birth_date: "1960-01-01" };
    const v = { ...toForm(original), body_mass_kg: "71", notes: "" };
    const { payload } = fromForm(v, original, PATIENT_FIELDS, today);
    expect(payload).toEqual({ body_mass_kg: 71, notes: null });
    expect(isDirty(toForm(original), original)).toBe(false);
    expect(isDirty(v, original)).toBe(true);
  });

  it("takes the server's ranges when it publishes them", () => {
    const fields = withServerRanges(PATIENT_FIELDS, { body_mass_kg: { min: 20, max: 300 }, name: { maxLength: 200 } });
    expect(fields.map((f) => f.name)).toEqual(["name", "body_mass_kg"]);
    expect(fields[1].range).toEqual({ min: 20, max: 300 });
    const { issues } = fromForm({ name: "A", body_mass_kg: "280" }, { name: "A" }, fields, today);
    expect(issues).toEqual([]);
  });

  it("warns when a length is outside what the exoskeleton adjusts to", () => {
    const ua = PATIENT_FIELDS.find((f) => f.name === "upper_arm_length_mm")!;
    expect(outsideExoRange(ua, "360")).toBe(true);
    expect(outsideExoRange(ua, "310")).toBe(false);
    expect(outsideExoRange(ua, "")).toBe(false);
  });
});
