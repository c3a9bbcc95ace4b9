import { describe, expect, it } from "vitest";
import { classify, controlsFor, frameRow, handForceFromKeys, hud, isEstopKey, liveColumns, parseFrame, RingBuffer, safetyBanner } from "../live/state";

const frame = {
  type: "frame", t_s: 1.5, state: "running", mode: "active",
  q_rad: [Math.PI / 2, 0, null], q_d_rad: [0, 0, 0], x_ee_m: [0.1, 0.2, 0.3], x0_m: [0.1, 0.2, 0.3],
  tau_h_nm: [1, 2, 3], tau_h_f_nm: [0.5, 1, 1.5], u_cmd: [4, 5, 6], u_applied: [4, 5, 0],
  safety: { state: "ok", cause: null, intervening: [], deviation_m: 0.01 },
  game: { enabled: true, ball_m: [0, 0, 0], ball_index: 3, flash_on: true, radius_m: 0.03, score: 2, misses: 1, complete: false, last_time_to_target_s: 2.5, mean_time_to_target_s: 3, ball_age_s: 1.2 },
  params: { K1: 200 }, params_version: 1,
};

describe("stream frames", () => {
  it("parses a frame from JSON and refuses other messages", () => {
    expect(parseFrame(JSON.stringify(frame))!.t_s).toBe(1.5);
    expect(parseFrame({ type: "event", kind: "x" })).toBeNull();
    expect(parseFrame("{not json")).toBeNull();
  });

  it("makes a plot row in degrees, with null as a gap", () => {
    const row = frameRow(parseFrame(frame)!, 3);
    expect(row.length).toBe(liveColumns(3).length);
    expect(row[0]).toBe(1.5);
    expect(row[1]).toBeCloseTo(90);
    expect(Number.isNaN(row[3])).toBe(true);
    expect(row[1 + 5 * 3 + 2]).toBe(0);
  });
});

describe("RingBuffer", () => {
  it("keeps the newest rows in time order", () => {
    const b = new RingBuffer(["t", "v"], 3);
    for (let i = 0; i < 5; i++) b.push([i, i * 10]);
    expect(b.length).toBe(3);
    expect(b.view()).toEqual([[2, 3, 4], [20, 30, 40]]);
    expect(b.last("v")).toBe(40);
    b.push([5, NaN]);
    expect(b.view()[1]).toEqual([30, 40, null]);
  });
});

describe("controls per state", () => {
  it("offers what the session state allows and e-stop until it has ended", () => {
    expect(controlsFor("created")).toMatchObject({ start: true, pause: false, stop: false, estop: true, tune: false });
    expect(controlsFor("running")).toMatchObject({ start: false, pause: true, resume: false, stop: true, estop: true, tune: true });
    expect(controlsFor("paused")).toMatchObject({ pause: false, resume: true, stop: true, tune: true });
    for (const s of ["stopped", "estopped", "faulted", "interrupted"]) expect(controlsFor(s)).toMatchObject({ start: false, pause: false, resume: false, stop: false, estop: false });
  });
});

describe("safety banner", () => {
  it("says what fired and why", () => {
    expect(safetyBanner({ state: "stopped", cause: "hand 0.12 m from the path (limit 0.10 m): deviation stop", intervening: [], deviation_m: 0.12 }, "stopped")).toEqual({ level: "stop", what: "deviation", why: "hand 0.12 m from the path (limit 0.10 m): deviation stop" });
    expect(safetyBanner({ state: "estop", cause: "e-stop by request", intervening: [], deviation_m: null }, "estopped").what).toBe("estop");
    expect(safetyBanner({ state: "ok", cause: null, intervening: ["joint_range"], deviation_m: 0 }, "running")).toEqual({ level: "warn", what: "limiting", why: "joint_range" });
    expect(safetyBanner({ state: "ok", cause: null, intervening: [], deviation_m: 0 }, "running").level).toBe("ok");
    expect(safetyBanner({ state: "paused", cause: "no heartbeat for 5.0 s", intervening: [], deviation_m: 0 }, "paused")).toMatchObject({ level: "warn", what: "watchdog" });
  });
  it("classifies causes", () => {
    expect(classify("non-finite command (NaN)", "fault")).toBe("nan");
    expect(classify("joint 2 beyond its range", "fault")).toBe("range");
    expect(classify("joint 1 overspeed", "fault")).toBe("speed");
  });
});

describe("keyboard", () => {
  it("turns held arrow keys into a hand force in the world frame", () => {
    expect(handForceFromKeys(["ArrowUp"])).toEqual([10, 0, 0]);
    expect(handForceFromKeys(["PageUp"], true)).toEqual([0, 0, 25]);
    expect(handForceFromKeys(["ArrowUp", "ArrowDown"])).toEqual([0, 0, 0]);
    const d = handForceFromKeys(["ArrowUp", "ArrowLeft"]);
    expect(Math.hypot(...d)).toBeCloseTo(10);
  });
  it("stops on Escape anywhere, on Space unless typing", () => {
    expect(isEstopKey({ key: "Escape" }, true)).toBe(true);
    expect(isEstopKey({ key: " ", code: "Space" }, false)).toBe(true);
    expect(isEstopKey({ key: " ", code: "Space" }, true)).toBe(false);
    expect(isEstopKey({ key: "a" }, false)).toBe(false);
  });
  it("gives the HUD numbers", () => {
    expect(hud(frame.game)).toEqual({ score: 2, touched: 2, missed: 1, ballAge: 1.2, mean: 3, last: 2.5 });
    expect(hud(null)).toBeNull();
  });
});
