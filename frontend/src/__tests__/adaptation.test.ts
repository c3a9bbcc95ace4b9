import { afterEach, beforeEach, describe, expect, it } from "vitest";
import type { Meta } from "../api";
import { aanFromForm, aanText, aanToForm } from "../adaptation";
import { setMeta } from "../meta";
import META from "./fixtures/meta.json";

const meta = META as unknown as Meta;

beforeEach(() => setMeta(meta));
afterEach(() => setMeta(null));

describe("assist-as-needed in the plan editor", () => {
  it("sends only what the therapist typed, the band as shares, and keeps the plan's other game settings", () => {
    const f = { ...aanToForm(null, null), on: true, k1: true, lo: "60", window: "5", kMax: "600", ballTime: "8" };
    const { adaptation, game, issues } = aanFromForm(f, { radius_m: 0.04 });
    expect(issues).toEqual({});
    expect(adaptation).toEqual({ adapt: ["support", "K1"], target_success: [0.6, 0.85], window_balls: 5, K1_max: 600 });
    expect(game).toEqual({ radius_m: 0.04, ball_timeout_s: 8 });
    // and back: the form shows what the plan holds
    const back = aanToForm(adaptation, game);
    expect([back.on, back.support, back.k1, back.lo, back.hi, back.window, back.kMax, back.ballTime]).toEqual([true, true, true, "60", "85", "5", "600", "8"]);
  });

  it("names what is missing or not a number before sending; off sends none but keeps the time per ball", () => {
    const f = { ...aanToForm(null, null), on: true, support: false, k1: false, lo: "abc" };
    expect(aanFromForm(f, null).issues).toEqual({ adaptation: "pick", "adaptation.target_success": "number", "game.ball_timeout_s": "missing" });
    const off = aanFromForm({ ...f, on: false, ballTime: "6" }, null);
    expect(off).toEqual({ adaptation: null, game: { ball_timeout_s: 6 }, issues: {} });
  });

  it("says the plan's adaptation in words, the server's defaults for the keys it leaves out", () => {
    expect(aanText(null, null, "en")).toBeNull();
    expect(aanText({ adapt: ["support", "K1"], support_pct_max: 60 }, { ball_timeout_s: 8 }, "en")).toBe(
      "Assist-as-needed: support 0–60 %, guidance K₁ 0–800 N/m; success band 70–85 % over 10 balls; 8 s per ball",
    );
    expect(aanText({ adapt: ["K1"] }, { ball_timeout_s: 2 }, "zh")).toBe("按需辅助：引导 K₁ 0–800 N/m；成功率区间 70–85 %（最近 10 个球）；每球 2 秒");
  });
});
