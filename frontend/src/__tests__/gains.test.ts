import { describe, expect, it } from "vitest";
import { changedParams, checkGain, defaultParams, fromSlider, gainsFor, mergeRanges, toSlider, validRangeText } from "../gains";

describe("gains", () => {
  it("has the seeds' defaults for the active mode (seed 001 section 3.2)", () => {
    const p = defaultParams("active");
    expect(p).toMatchObject({ K1: 800, K2: 2, sigma: 0.05, mu: 2, eta: 1, lambda: 2, rho: 0.3, q: 900, epsilon: 10, F_g: [0, 0, 0] });
    expect(defaultParams("passive")).toEqual({ kp: 0.001, ki: 0.2, kd: 0 });
    expect(Object.keys(defaultParams("passive", "dim_ap"))).toContain("gamma");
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

  it("checks typed values against the range", () => {
    const k2 = gainsFor("active").find((g) => g.name === "K2")!;
    expect(checkGain(k2, "3,5")).toEqual({ value: 3.5 });
    expect(checkGain(k2, "0")).toEqual({ error: "range" });
    // typed values may go beyond the slider's span, up to what the controller accepts
    expect(checkGain(k2, "500")).toEqual({ value: 500 });
    expect(checkGain(k2, "20000")).toEqual({ error: "range" });
    expect(validRangeText(k2)).toBe("0 < K₂ ≤ 10000");
    expect(checkGain(k2, "x")).toEqual({ error: "number" });
  });

  it("takes server ranges in either shape", () => {
    const g = mergeRanges(gainsFor("active"), { K1: [0, 1000], K2: { min: 0.5, max: 10 } });
    expect(g.find((x) => x.name === "K1")).toMatchObject({ min: 0, max: 1000 });
    expect(g.find((x) => x.name === "K2")).toMatchObject({ min: 0.5, max: 10 });
  });

  it("sends only what changed", () => {
    expect(changedParams({ K1: 200, F_g: [0, 0, 0] }, { K1: 800, F_g: [0, 0, 0] })).toEqual({ K1: 800 });
  });
});
