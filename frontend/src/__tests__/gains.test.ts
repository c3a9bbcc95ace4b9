import { afterEach, beforeEach, describe, expect, it } from "vitest";
import type { Meta } from "../api";
import { changedParams, checkGain, defaultParams, FG_RANGE, FIXED_PARAM_LABELS, fixedParamText, fromSlider, gainsFor, hasFg, mergeRanges, toSlider, unitText, validRangeText } from "../gains";
import { controllersFor, isFinalState, setMeta } from "../meta";
import META from "./fixtures/meta.json";

const meta = META as unknown as Meta;

beforeEach(() => setMeta(meta));
afterEach(() => setMeta(null));

describe("gains", () => {
  it("takes the defaults from the server, per device (seed 001 section 3.2 on the motor arm)", () => {
    const p = defaultParams("active", null, "motor3");
    expect(p).toMatchObject({ K1: 800, K2: 2, sigma: 0.05, mu: 2, eta: 1, lambda: 2, rho: 0.3, q: 900, epsilon: 10, F_g: [0, 0, 0] });
    expect(defaultParams("active", null, "pam3").K1).toBe(50);
    expect(defaultParams("passive", "pid", "pam3")).toEqual({ kp: 0.001, ki: 0.2, kd: 0 });
    expect(Object.keys(defaultParams("passive", "dim_ap", "pam3"))).toContain("gamma");
    expect(hasFg("active")).toBe(true);
    expect(hasFg("passive")).toBe(false);
  });

  it("maps slider positions to values and back, linear and logarithmic", () => {
    const k1 = gainsFor("active").find((g) => g.name === "K1")!;
    expect(fromSlider(k1, toSlider(k1, 800))).toBe(800);
    const q = gainsFor("active").find((g) => g.name === "q")!;
    expect(q.log).toBe(true);
    expect(Math.abs(fromSlider(q, toSlider(q, 900)) - 900) / 900).toBeLessThan(0.01);
    expect(fromSlider(k1, 0)).toBe(k1.min);
    expect(fromSlider(k1, 1000)).toBe(k1.max);
  });

  it("checks typed values against the server's valid range, not the slider's working range", () => {
    const k2 = gainsFor("active").find((g) => g.name === "K2")!;
    expect([k2.min, k2.max]).toEqual([0.1, 50]);                  // the working range: a clinical choice
    expect(k2.unit).toBe("N·s/m");
    expect(checkGain(k2, "3,5")).toEqual({ value: 3.5 });
    expect(checkGain(k2, "0")).toEqual({ error: "range" });
    expect(checkGain(k2, "500")).toEqual({ value: 500 });
    expect(checkGain(k2, "20000")).toEqual({ error: "range" });
    expect(validRangeText(k2)).toBe("0 < K₂ ≤ 10000");
    expect(checkGain(k2, "x")).toEqual({ error: "number" });
    expect([FG_RANGE.validMin, FG_RANGE.validMax]).toEqual([-100, 100]);
  });

  it("holds typed values to the working range until the server's document is in", () => {
    const k2 = gainsFor("active", null, null, null).find((g) => g.name === "K2")!;
    expect(k2.validMax).toBeUndefined();
    expect(checkGain(k2, "500")).toEqual({ error: "range" });
    expect(checkGain(k2, "20")).toEqual({ value: 20 });
  });

  it("takes server ranges in either shape", () => {
    const g = mergeRanges(gainsFor("active"), { K1: [0, 1000], K2: { min: 0.5, max: 10 } });
    expect(g.find((x) => x.name === "K1")).toMatchObject({ min: 0, max: 1000 });
    expect(g.find((x) => x.name === "K2")).toMatchObject({ min: 0.5, max: 10 });
  });

  it("sends only what changed", () => {
    expect(changedParams({ K1: 200, F_g: [0, 0, 0] }, { K1: 800, F_g: [0, 0, 0] })).toEqual({ K1: 800 });
  });

  it("writes the server's units the app's way", () => {
    expect(unitText("N s/m")).toBe("N·s/m");
    expect(unitText("1")).toBe("");
    expect(unitText("N m")).toBe("N·m");
  });
});

describe("meta", () => {
  it("offers the controllers the device has defaults for", () => {
    expect(controllersFor("passive", "pam3")).toEqual(["pid", "dim_ap"]);
    expect(controllersFor("passive", "motor5")).toEqual(["pid"]);
    expect(controllersFor("active", "motor3")).toEqual(["mfasmc"]);
  });

  it("knows the final states from the server", () => {
    expect(isFinalState("cancelled")).toBe(true);
    expect(isFinalState("running")).toBe(false);
  });
});

describe("the settings a panel has no slider for", () => {
  it("are said in words with the server's units, never by their API keys, in both languages", () => {
    const sliders = new Set<string>(["F_g", "support_pct"]);
    for (const mode of ["passive", "active", "resistance"]) for (const c of ["pid", "dim_ap", "mfasmc"]) for (const g of gainsFor(mode, c)) sliders.add(g.name);
    const fixed = new Map<string, unknown>();
    for (const d of meta.devices) for (const byCtrl of Object.values(d.defaults)) for (const p of Object.values(byCtrl)) for (const [k, v] of Object.entries(p)) if (!sliders.has(k)) fixed.set(k, v);
    expect(fixed.size).toBeGreaterThan(5);
    for (const [k, v] of fixed) {
      expect(FIXED_PARAM_LABELS[k], `no words for ${k}`).toBeDefined();
      for (const l of ["en", "zh"] as const) {
        const text = fixedParamText(k, v, l);
        expect(text).not.toContain(k);
        expect(text.startsWith(FIXED_PARAM_LABELS[k][l])).toBe(true);
      }
    }
    expect(fixedParamText("bumpless_s", 0.2, "en")).toBe("blend time of a change 0.2\u2009s");
    expect(fixedParamText("error_unit", "deg", "zh")).toBe("PID 误差单位 度");
  });
});
