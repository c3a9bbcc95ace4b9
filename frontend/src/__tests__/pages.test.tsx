import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import { render } from "preact";
import { PatientList } from "../pages/PatientList";
import { PatientPage } from "../pages/PatientPage";
import { setLang } from "../i18n";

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
