import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import { render } from "preact";
import { PatientList } from "../pages/PatientList";
import { PatientPage } from "../pages/PatientPage";
import { SessionReview } from "../pages/SessionReview";
import { setLang } from "../i18n";
import { setMeta } from "../meta";
import META from "./fixtures/meta.json";

const EVIL = 'Li <img src=x onerror="window.__pwned=1"><script>window.__pwned=2</script>';
const patient = {
  id: 7, name: EVIL, record_number: "R-<b>7</b>", birth_date: "1960-02-01", sex: "female", affected_side: "right",
  diagnosis: "<i>stroke</i>", body_mass_kg: 60, upper_arm_length_mm: 360, forearm_length_mm: 250, shoulder_width_mm: 200,
  chest_depth_mm: null, notes: null, archived: false, created_at: "2026-01-01T10:00:00Z", updated_at: "2026-01-02T10:00:00Z",
};

function json(body: unknown, status = 200) {
  return new Response(JSON.stringify(body), { status, headers: { "content-type": "application/json" } });
}

async function until(cond: () => boolean, ms = 2000) {
  const t0 = Date.now();
  while (!cond()) {
    if (Date.now() - t0 > ms) throw new Error("timed out: " + document.body.innerHTML.slice(0, 400));
    await new Promise((r) => setTimeout(r, 20));
  }
}

let root: HTMLElement;
beforeEach(() => {
  setLang("en");
  root = document.createElement("div");
  document.body.appendChild(root);
  (window as unknown as Record<string, unknown>).__pwned = undefined;
});
afterEach(() => {
  render(null, root);
  root.remove();
  vi.unstubAllGlobals();
});

describe("pages show user data as text", () => {
  it("lists a patient whose name is HTML without making elements of it", async () => {
    const calls: string[] = [];
    vi.stubGlobal("fetch", vi.fn(async (url: string) => {
      calls.push(url);
      return json({ items: [patient], total: 1 });
    }));
    render(<PatientList />, root);
    await until(() => root.querySelector("table.patients") !== null);
    const link = root.querySelector("a.patient-name")!;
    expect(link.textContent).toBe(EVIL);
    expect(root.querySelector("table img, table script, table b, table i")).toBeNull();
    expect((window as unknown as Record<string, unknown>).__pwned).toBeUndefined();
    expect(calls[0]).toBe("/api/v1/patients?limit=25&offset=0");
  });

  it("shows the record, warns about the upper arm the exoskeleton cannot fit, and keeps the HTML inert", async () => {
    vi.stubGlobal("fetch", vi.fn(async (url: string) => (url.includes("openapi") ? json({}, 404) : json(patient))));
    render(<PatientPage params={{ id: "7" }} path="/patients/7" />, root);
    await until(() => root.querySelector("h1 .patient-name") !== null);
    expect(root.querySelector("h1 .patient-name")!.textContent).toBe(EVIL);
    expect(root.querySelector("h1 img, .record img, .record i")).toBeNull();
    const ua = root.querySelector('[data-field="upper_arm_length_mm"]')!;
    expect(ua.textContent).toContain("360");
    expect(ua.textContent).toContain("exoskeleton adjusts 290–350");
  });

  it("puts the server's 422 on the field it names", async () => {
    vi.stubGlobal("fetch", vi.fn(async (url: string, init?: RequestInit) => {
      if (url.includes("openapi")) return json({}, 404);
      if (init?.method === "POST") return json({ detail: [{ type: "value_error", loc: ["body", "birth_date"], msg: "Value error, birth date before 1900-01-01 is not plausible" }] }, 422);
      return json(patient);
    }));
    render(<PatientPage params={{}} path="/patients/new" />, root);
    await until(() => root.querySelector(".record-form") !== null);
    const set = (name: string, v: string) => {
      const el = root.querySelector<HTMLInputElement>(`[data-field="${name}"] input`)!;
      el.value = v;
      el.dispatchEvent(new Event("input", { bubbles: true }));
    };
    set("name", "A");
    set("record_number", "R-1");
    set("birth_date", "1890-01-01");
    await new Promise((r) => setTimeout(r, 0));
    root.querySelector<HTMLFormElement>("form.record-form")!.dispatchEvent(new Event("submit", { bubbles: true, cancelable: true }));
    await until(() => root.querySelector('[data-field="birth_date"] .error') !== null);
    expect(root.querySelector('[data-field="birth_date"] .error')!.textContent).toBe("Birth date before 1900-01-01 is not plausible");
    expect(root.querySelector(".banner-error")!.textContent).toContain("Please correct the fields marked below");
  });

  it("says the typed birth date unambiguously and warns, with the value, about an arm the exoskeleton cannot fit", async () => {
    vi.stubGlobal("fetch", vi.fn(async (url: string) => (url.includes("openapi") ? json({}, 404) : json(patient))));
    render(<PatientPage params={{}} path="/patients/new" />, root);
    await until(() => root.querySelector(".record-form") !== null);
    const set = (name: string, v: string) => {
      const el = root.querySelector<HTMLInputElement>(`[data-field="${name}"] input`)!;
      el.value = v;
      el.dispatchEvent(new Event("input", { bubbles: true }));
    };
    set("birth_date", "1958-03-02");
    set("upper_arm_length_mm", "280");
    await until(() => root.querySelector('[data-testid="birth_date-reads"]') !== null);
    expect(root.querySelector('[data-testid="birth_date-reads"]')!.textContent).toContain("2 Mar 1958");
    expect(root.querySelector('[data-field="upper_arm_length_mm"] .warn')!.textContent).toContain("280\u2009mm is outside what the exoskeleton adjusts to (290–350\u2009mm)");
    setLang("zh");
    await until(() => root.querySelector('[data-testid="birth_date-reads"]')!.textContent!.includes("1958-03-02"));
  });
});

describe("the session history and the review say why a session ended and what it gave", () => {
  const meta = META;
  afterEach(() => setMeta(null));
  const base = { patient_id: 7, therapist_id: 1, controller: null, config: { duration_s: 30, params: {} }, created_at: "2026-01-03T10:00:00Z", started_at: "2026-01-03T10:00:00Z", ended_at: "2026-01-03T10:00:30Z", steps_run: 30000, fault_reason: null, metrics: null, log_bytes: 1000 };
  const sessions = [
    { ...base, id: 11, device: "motor5", mode: "active", state: "stopped", plan_id: null, end_reason: "safety_stop", end_detail: { guard: "deviation_stop", deviation_m: 0.112, limit_m: 0.1 }, dose: null },
    { ...base, id: 12, device: "motor3", mode: "active", state: "created", plan_id: 3, started_at: null, ended_at: null, end_reason: null, end_detail: null, dose: null },
    { ...base, id: 14, kind: "assessment", protocol: "reaching", device: "motor3", mode: "active", state: "stopped", plan_id: null, end_reason: "completed", end_detail: null, dose: null, metrics: { duration_s: 30, path_rmse_m: 0.05, sparc: -2.5, balls_touched: 0 } },
    { ...base, id: 13, device: "motor3", mode: "active", state: "stopped", plan_id: 3, end_reason: "completed", end_detail: { cause: "planned duration 30 s reached" }, dose: { running_s: 30, running_s_by_mode: { active: 30 }, gains: { K1: { mean: 533.3, min: 200, max: 800 }, K2: { mean: 2, min: 2, max: 2 }, sigma: { mean: 0.05, min: 0.05, max: 0.05 } }, balls_touched: 9, balls_missed: 2, patient_work_j: 1.2, robot_work_j: 20.5, changes: 2 } },
  ];
  const plan = { id: 3, patient_id: 7, device: "motor3", mode: "active", controller: null, params: {}, trajectory: { kind: "line" }, sessions_prescribed: 10, minutes_per_session: 0.5, target_repetitions: 12, sessions_per_week: 3, sessions_done: 1, notes: null, archived: false, created_by_id: 1, created_at: "2026-01-01T10:00:00Z", updated_at: "2026-01-01T10:00:00Z" };

  function fake(posts: string[]) {
    return vi.fn(async (url: string, init?: RequestInit) => {
      if (init?.method === "POST") posts.push(url);
      if (url.endsWith("/meta")) return json(meta);
      if (url.endsWith("/cancel")) return json({ ...sessions[1], state: "cancelled", end_reason: "cancelled", end_detail: { user_id: 1 } });
      if (url.includes("/plans")) return json({ items: [plan], total: 1 });
      if (url.includes("/progress")) return json({});
      if (url.includes("/patients/7/sessions")) return json({ items: sessions, total: sessions.length });
      if (url.includes("/sessions/13/events")) return json({ items: [{ seq: 5, t_s: 10, kind: "params.changed", message: "changed K1 800 -> 200", data: { changes: { K1: { old: 800, new: 200 } } }, user_id: 4, created_at: "2026-01-03T10:00:10Z" }], total: 1 });
      if (url.includes("/sessions/13/samples")) return json({ columns: ["t_s"], n: 0, data: { t_s: [] } });
      if (url.includes("/sessions/13")) return json(sessions.find((s) => s.id === 13));
      return json(patient);
    });
  }

  it("lists the end reason in words and cancels a session that never started", async () => {
    const posts: string[] = [];
    vi.stubGlobal("fetch", fake(posts));
    vi.stubGlobal("confirm", () => true);
    render(<PatientPage params={{ id: "7", tab: "sessions" }} path="/patients/7/sessions" />, root);
    await until(() => root.querySelector("tr[data-session-id='11'] [data-testid=end-reason]") !== null);
    expect(root.querySelector("tr[data-session-id='11'] [data-testid=end-reason]")!.textContent).toBe("Stopped by the safety supervisor: the hand left the path by 112 mm (limit 100 mm)");
    expect(root.querySelector("tr[data-session-id='13'] [data-testid=end-reason]")!.textContent).toBe("Completed: the planned 0.5 min were reached");
    expect(root.querySelector("tr[data-session-id='13']")!.textContent).toContain("Plan 1");
    // an assessment ran no training path and no game: no training outcome in its row, where its results are
    const assess = root.querySelector("tr[data-session-id='14']")!;
    expect(assess.querySelector("[data-testid=session-assessment]")!.textContent).toBe("Assessment: reaching");
    expect(assess.querySelector("[data-testid=assessment-metrics-note]")!.textContent).toBe("Results on the Progress tab (training outcomes do not apply)");
    expect(assess.querySelectorAll("td.num").length).toBe(0);
    expect(root.querySelector("tr[data-session-id='13']")!.querySelectorAll("td.num").length).toBe(5);
    root.querySelector<HTMLButtonElement>("tr[data-session-id='12'] [data-testid=cancel-session]")!.click();
    await until(() => root.querySelector("tr[data-session-id='12'] [data-testid=end-reason][data-reason=cancelled]") !== null);
    expect(posts).toEqual(["/api/v1/sessions/12/cancel"]);
  });

  it("shows the dose with the time-weighted gains against the plan's target, and who changed what", async () => {
    vi.stubGlobal("fetch", fake([]));
    render(<SessionReview params={{ id: "13" }} />, root);
    await until(() => root.querySelector("[data-testid=dose] tr[data-gain=K1]") !== null && root.textContent!.includes("target 12"));
    const k1 = root.querySelector("[data-testid=dose] tr[data-gain=K1]")!.textContent!;
    expect(k1).toContain("533.3\u2009N/m");
    expect(k1).toContain("200 – 800\u2009N/m");
    expect(root.querySelector("[data-testid=dose]")!.textContent).toContain("9 touched, 2 missed · target 12");
    expect(root.querySelector("[data-testid=dose] tr[data-gain=sigma]")).toBeNull();        // unchanged law settings fold away
    expect(root.querySelector("[data-testid=end-reason]")!.textContent).toBe("Completed: the planned 0.5 min were reached");
    await until(() => root.textContent!.includes("K₁ 800 → 200 (by user 4)"));
  });
});
