import { afterEach, describe, expect, it } from "vitest";
import { setLang } from "../i18n";
import { changeText, doseView, endReasonText, gainNumber, planDoseText, planNumbers, trajectoryText } from "../sessionText";
import { lengthOverride, strengthIssue } from "../sessionForm";

const ended = (end_reason: string, end_detail: Record<string, unknown>, dose: Record<string, unknown> | null = null) =>
  ({ end_reason, end_detail, dose, fault_reason: null, state: "stopped" }) as Parameters<typeof endReasonText>[0];

afterEach(() => setLang("en"));

describe("why a session ended, in words", () => {
  it("names the guard and its value for a deviation stop, in English and Chinese", () => {
    const s = ended("safety_stop", { guard: "deviation_stop", deviation_m: 0.1123, limit_m: 0.1, cause: "end point 112 mm from the path (limit 100 mm)" });
    expect(endReasonText(s, { l: "en" })).toBe("Stopped by the safety supervisor: the hand left the path by 112 mm (limit 100 mm)");
    expect(endReasonText(s, { l: "zh" })).toBe("被安全监控停止：手部偏离路径 112 mm（限值 100 mm）");
  });

  it("says who stopped, and that it ended early against the plan", () => {
    const s = ended("stopped", { user_id: 3 }, { running_s: 125 });
    expect(endReasonText(s, { me: 3, plannedMin: 10, l: "en" })).toBe("Stopped by you after 2 min 05 s of the planned 10 min");
    expect(endReasonText(s, { me: 4, l: "en" })).toBe("Stopped by user 3");
  });

  it("reads the joint's own value of a per-joint trip", () => {
    const s = ended("safety_stop", { guard: "overspeed", joint: "elbow_flexion", qdot_rad_s: [0, 0.1, 3.2] });
    expect(endReasonText(s, { jointNames: ["shoulder_abduction", "shoulder_flexion", "elbow_flexion"], l: "en" })).toBe("Stopped by the safety supervisor: the elbow flexion moved too fast (183°/s)");
  });

  it("says completed, e-stops with their source, cancels, faults", () => {
    expect(endReasonText(ended("completed", { cause: "planned duration 30 s reached" }), { plannedMin: 0.5, l: "en" })).toBe("Completed: the planned 0.5 min were reached");
    expect(endReasonText(ended("estop", { user_id: 2, source: "stream" }), { me: 2, l: "en" })).toBe("Emergency stop by you from the live page");
    expect(endReasonText(ended("cancelled", { user_id: 2 }), { me: 2, l: "zh" })).toBe("未开始即取消（您）");
    expect(endReasonText(ended("fault", { cause: "bridge lost" }), { l: "en" })).toBe("Fault: bridge lost");
    expect(endReasonText({ ...ended("completed", {}), end_reason: null }, {})).toBeNull();
  });
});

describe("the dose", () => {
  it("keeps the time-weighted gains, vectors component by component", () => {
    const d = doseView({ running_s: 30, running_s_by_mode: { active: 30 }, gains: { K1: { mean: 533.3333, min: 200, max: 800 }, F_g: { mean: [0, 0, 2.5], min: [0, 0, 0], max: [0, 0, 5] } }, balls_touched: 4, balls_missed: 1, patient_work_j: 1.5, robot_work_j: null, changes: 3 })!;
    expect(d.gains.find((g) => g.name === "K1")!.mean).toBe(533.3333);
    expect(d.gains.find((g) => g.name === "F_g")!.max).toEqual([0, 0, 5]);
    expect(d.byMode).toEqual([{ mode: "active", s: 30 }]);
    expect([d.touched, d.missed, d.patientWorkJ, d.robotWorkJ, d.changes]).toEqual([4, 1, 1.5, null, 3]);
    expect(gainNumber(533.3333)).toBe("533.3");
    expect(gainNumber(0.05)).toBe("0.05");
    expect(doseView(null)).toBeNull();
  });

  it("says a parameter change as old -> new and who made it", () => {
    const e = { kind: "params.changed", data: { changes: { K1: { old: 800, new: 200 }, F_g: { old: [0, 0, 0], new: [0, 0, 5] } } }, user_id: 1 };
    expect(changeText(e, 1, "en", (n) => (n === "K1" ? "K₁" : n))).toBe("K₁ 800 → 200, F_g (0, 0, 0) → (0, 0, 5) (by you)");
    expect(changeText({ kind: "mode.changed", data: { mode: "passive" }, user_id: 5 }, 1, "en")).toBe("mode → Passive (by user 5)");
    expect(changeText({ kind: "game.touch", data: {}, user_id: null }, 1, "en")).toBeNull();
    // assist-as-needed's own change: no user, said as its
    const a = { kind: "params.changed", data: { by: "adaptation", changes: { support_pct: { old: 40, new: 36 } } }, user_id: null };
    expect(changeText(a, 1, "en", (n) => (n === "support_pct" ? "arm-weight support" : n))).toBe("arm-weight support 40 → 36 (by assist-as-needed)");
    expect(changeText(a, 1, "zh")).toBe("support_pct 40 → 36（按需辅助）");
  });
});

describe("a plan in words", () => {
  it("says the trajectory with a clinician's units and the dose in sentences", () => {
    expect(trajectoryText({ kind: "line", speed_m_s: 0.05 }, "en")).toBe("Straight reach (line) · speed of the reach 50\u2009mm/s");
    expect(planDoseText({ minutes_per_session: 10, sessions_per_week: 3, target_repetitions: 20 }, "en")).toBe("10 min per session · 3 sessions a week · 20 balls per session");
    expect(planDoseText({ minutes_per_session: null, sessions_per_week: null, target_repetitions: null }, "en")).toBe("until stopped");
    expect([...planNumbers([{ id: 9 }, { id: 4 }]).entries()]).toEqual([[4, 1], [9, 2]]);
  });

  it("takes a length for this session only when it differs from the plan's", () => {
    expect(lengthOverride("", 10)).toEqual({});
    expect(lengthOverride("10", 10)).toEqual({});
    expect(lengthOverride("0,25", 10)).toEqual({ duration_s: 15 });
    expect(lengthOverride("0", 10)).toEqual({ issue: "range" });
    expect(lengthOverride("x", 10)).toEqual({ issue: "number" });
    expect(strengthIssue("moderate", "7")).toBe("range");
    expect(strengthIssue("", "7")).toBeNull();
  });
});
