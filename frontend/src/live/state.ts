/**
 * State of the live session page, as pure functions and a ring buffer, so it can be tested without a browser:
 * the stream frame (sim/session/core.py `SessionCore.frame()`), the rolling plot window, which controls a
 * session state allows, the safety banner's words, and the keyboard hand force.
 *
 * No DOM, no fetch, no WebSocket here.
 */

/** One frame of `WS /sessions/{id}/stream` (`type: "frame"`); angles in rad, lengths in m, torques in N m. */
export interface Frame {
  type: "frame";
  t_s: number;
  ref_t_s?: number;
  step?: number;
  state: string;
  mode: string;
  controller?: string | null;
  q_rad: (number | null)[];
  qdot_rad_s?: (number | null)[];
  q_d_rad: (number | null)[];
  x_ee_m: (number | null)[];
  x0_m: (number | null)[];
  s_m?: number | null;
  tau_h_nm: (number | null)[];
  tau_h_f_nm: (number | null)[];
  u_cmd: (number | null)[];
  u_applied: (number | null)[];
  actuator?: (number | null)[];
  hand_force_n?: (number | null)[];
  safety: SafetyStatus;
  game: GameState | null;
  params: Record<string, unknown>;
  params_version?: number;
  /** assist-as-needed in force (null or absent: none) */
  adaptation?: AdaptationStatus | null;
}

export interface AdaptationStatus {
  success_rate: number | null;
  balls_in_window: number;
  window_balls: number;
  target_success: number[];
  adapt: string[];
  /** the assistance now and where it ramps to, 0-1 of the therapist's range */
  level: number;
  target_level: number;
}

export interface SafetyStatus {
  /** "ok" | "paused" | "stopped" | "fault" | "estop" */
  state: string;
  cause: string | null;
  intervening: string[];
  deviation_m: number | null;
}

export interface GameState {
  enabled: boolean;
  ball_m: number[] | null;
  ball_index: number;
  flash_on: boolean;
  radius_m: number;
  score: number;
  misses: number;
  complete: boolean;
  last_time_to_target_s: number | null;
  mean_time_to_target_s: number | null;
  ball_age_s: number | null;
}

const num = (v: unknown): number => (typeof v === "number" && Number.isFinite(v) ? v : NaN);

/** Accepts a frame from the socket (a JSON string or object); null when it is not a frame. */
export function parseFrame(msg: unknown): Frame | null {
  let o: unknown = msg;
  if (typeof msg === "string") {
    try {
      o = JSON.parse(msg);
    } catch {
      return null;
    }
  }
  if (!o || typeof o !== "object") return null;
  const f = o as Partial<Frame>;
  if (f.type !== undefined && f.type !== "frame") return null;
  if (typeof f.t_s !== "number" || !Array.isArray(f.q_rad)) return null;
  return {
    ...(f as Frame),
    q_d_rad: f.q_d_rad ?? [],
    x_ee_m: f.x_ee_m ?? [],
    x0_m: f.x0_m ?? [],
    tau_h_nm: f.tau_h_nm ?? [],
    tau_h_f_nm: f.tau_h_f_nm ?? [],
    u_cmd: f.u_cmd ?? [],
    u_applied: f.u_applied ?? [],
    safety: f.safety ?? { state: "ok", cause: null, intervening: [], deviation_m: null },
    game: f.game ?? null,
    params: f.params ?? {},
  };
}

export const RAD2DEG = 180 / Math.PI;

/**
 * The last `windowS` seconds of the stream for the live plots: columns of Float64Array, oldest first when read
 * through `view()`. Memory is fixed (capacity rows); pushing never allocates.
 */
export class RingBuffer {
  readonly capacity: number;
  readonly names: string[];
  private cols: Float64Array[];
  private head = 0; // next write index
  private count = 0;
  /** bumped on every push, so a frame loop redraws only when there is something new */
  version = 0;

  constructor(names: string[], capacity: number) {
    this.names = names;
    this.capacity = capacity;
    this.cols = names.map(() => new Float64Array(capacity));
  }

  get length(): number {
    return this.count;
  }

  push(values: ArrayLike<number>): void {
    for (let c = 0; c < this.cols.length; c++) this.cols[c][this.head] = c < values.length ? values[c] : NaN;
    this.head = (this.head + 1) % this.capacity;
    if (this.count < this.capacity) this.count++;
    this.version++;
  }

  clear(): void {
    this.head = 0;
    this.count = 0;
    this.version++;
  }

  /** Columns in time order (copies: uPlot keeps the arrays it is given). NaN becomes null (a gap). */
  view(): (number | null)[][] {
    const start = (this.head - this.count + this.capacity) % this.capacity;
    return this.cols.map((col) => {
      const out: (number | null)[] = new Array(this.count);
      for (let i = 0; i < this.count; i++) {
        const v = col[(start + i) % this.capacity];
        out[i] = Number.isNaN(v) ? null : v;
      }
      return out;
    });
  }

  /** The newest row's value of column `name` (NaN when empty). */
  last(name: string): number {
    const c = this.names.indexOf(name);
    if (c < 0 || this.count === 0) return NaN;
    return this.cols[c][(this.head - 1 + this.capacity) % this.capacity];
  }
}

/** Column layout of the live buffer for a device with `dof` joints. */
export function liveColumns(dof: number): string[] {
  const v = (n: string) => Array.from({ length: dof }, (_, i) => `${n}_${i}`);
  return ["t_s", ...v("q"), ...v("q_d"), ...v("tau_h"), ...v("tau_h_f"), ...v("u_cmd"), ...v("u_applied")];
}

/** One buffer row from a frame: angles in degrees (clinicians read degrees), torques N m, commands as sent. */
export function frameRow(f: Frame, dof: number, out: Float64Array = new Float64Array(1 + 6 * dof)): Float64Array {
  out[0] = f.t_s;
  for (let i = 0; i < dof; i++) {
    out[1 + i] = num(f.q_rad[i]) * RAD2DEG;
    out[1 + dof + i] = num(f.q_d_rad[i]) * RAD2DEG;
    out[1 + 2 * dof + i] = num(f.tau_h_nm[i]);
    out[1 + 3 * dof + i] = num(f.tau_h_f_nm[i]);
    out[1 + 4 * dof + i] = num(f.u_cmd[i]);
    out[1 + 5 * dof + i] = num(f.u_applied[i]);
  }
  return out;
}

/**
 * Buffer rows (as `frameRow` makes them) from the samples JSON of the log (`GET /sessions/{id}/samples?format=json`:
 * `t_s`, `q_i`, `q_d_i`, `tau_h_i`, `tau_h_f_i`, `u_cmd_i`, `u_applied_i`, angles in rad): the live page of a
 * finished session shows its last seconds, on the same session clock as the stream's frames.
 */
export function rowsFromSamples(data: Record<string, (number | null)[] | undefined>, dof: number): Float64Array[] {
  const t = data.t_s ?? [];
  const col = (name: string) => data[name] ?? [];
  const groups: [string, number][] = [["q", RAD2DEG], ["q_d", RAD2DEG], ["tau_h", 1], ["tau_h_f", 1], ["u_cmd", 1], ["u_applied", 1]];
  const cols = groups.flatMap(([g, k]) => Array.from({ length: dof }, (_, i) => [col(`${g}_${i}`), k] as const));
  const rows: Float64Array[] = [];
  for (let r = 0; r < t.length; r++) {
    const out = new Float64Array(1 + 6 * dof);
    out[0] = num(t[r]);
    cols.forEach(([c, k], j) => (out[1 + j] = num(c[r]) * k));
    rows.push(out);
  }
  return rows;
}

// ---- which controls a state allows ----

/** The server's final states (GET /api/v1/meta `final_states`); this list stands only until the document is in. */
export const FINAL_STATES = ["stopped", "estopped", "faulted", "interrupted", "cancelled"];

export interface Controls {
  start: boolean;
  pause: boolean;
  resume: boolean;
  stop: boolean;
  /** e-stop is always offered while anything could move */
  estop: boolean;
  tune: boolean;
  handForce: boolean;
}

export function controlsFor(state: string | null | undefined): Controls {
  const s = state ?? "created";
  const final = FINAL_STATES.includes(s);
  return {
    start: s === "created",
    pause: s === "running",
    resume: s === "paused",
    stop: s === "running" || s === "paused",
    estop: !final,
    tune: s === "running" || s === "paused",
    handForce: !final,
  };
}

// ---- safety banner ----

/** ok: all clear; info: not a safety event (a pause the therapist asked for); warn: a guard acts or holds the
 * arm in a safe pause; stop: the session was stopped by the supervisor or the emergency stop. */
export type BannerLevel = "ok" | "info" | "warn" | "stop";

export interface SafetyBanner {
  level: BannerLevel;
  /** short name of what fired: i18n key suffix (`safety_what_<what>`) */
  what: string;
  /** the supervisor's cause in its own words, or the guard names acting right now */
  why: string | null;
}

const STOP_STATES = ["stopped", "fault", "estop"];

/** What the safety banner shows for the supervisor status (and the session state, for e-stop by request). */
export function safetyBanner(s: SafetyStatus | null | undefined, sessionState?: string | null): SafetyBanner {
  if (sessionState === "estopped" || s?.state === "estop") return { level: "stop", what: "estop", why: s?.cause ?? null };
  if (!s) return { level: "ok", what: "ok", why: null };
  if (STOP_STATES.includes(s.state)) return { level: "stop", what: classify(s.cause, s.state), why: s.cause };
  if (s.state === "paused") {
    // the Pause button trips the supervisor's paused state too: that is the therapist's request, not a guard
    if (/^paused by request$/.test((s.cause ?? "").trim())) return { level: "info", what: "paused_request", why: s.cause };
    return { level: "warn", what: classify(s.cause, "watchdog"), why: s.cause };
  }
  if (s.intervening && s.intervening.length) return { level: "warn", what: "limiting", why: s.intervening.join(", ") };
  if (sessionState === "faulted") return { level: "stop", what: "fault", why: s.cause };
  return { level: "ok", what: "ok", why: null };
}

/** The kind of intervention from the supervisor's cause text. */
export function classify(cause: string | null | undefined, fallback: string): string {
  const c = (cause ?? "").toLowerCase();
  if (/e-?stop|emergency/.test(c)) return "estop";
  if (/deviat|path/.test(c)) return "deviation";
  if (/patient's torque|interaction/.test(c)) return "interaction";
  if (/nan|inf|finite|malformed/.test(c)) return "nan";
  if (/range|limit/.test(c)) return "range";
  if (/speed|fast|overspeed/.test(c)) return "speed";
  if (/heartbeat|watchdog|silent/.test(c)) return "watchdog";
  if (/saturat/.test(c)) return "saturation";
  return fallback === "fault" ? "fault" : fallback === "stopped" ? "stopped" : fallback;
}

// ---- keyboard hand force (you play the patient) ----

/** world frame, z up: x forward (away from the patient), y to the left, z up */
export const HAND_KEYS: Record<string, [number, number, number]> = {
  ArrowUp: [1, 0, 0],
  ArrowDown: [-1, 0, 0],
  ArrowLeft: [0, 1, 0],
  ArrowRight: [0, -1, 0],
  PageUp: [0, 0, 1],
  PageDown: [0, 0, -1],
};
export const HAND_FORCE_N = 10;
export const HAND_FORCE_STRONG_N = 25;

/** The hand force (N, world frame) of the keys held; opposite keys cancel; diagonals keep the magnitude. */
export function handForceFromKeys(keys: Iterable<string>, strong = false): [number, number, number] {
  const f: [number, number, number] = [0, 0, 0];
  for (const k of keys) {
    const d = HAND_KEYS[k];
    if (!d) continue;
    f[0] += d[0];
    f[1] += d[1];
    f[2] += d[2];
  }
  const n = Math.hypot(f[0], f[1], f[2]);
  if (n === 0) return [0, 0, 0];
  const mag = strong ? HAND_FORCE_STRONG_N : HAND_FORCE_N;
  return [(f[0] / n) * mag, (f[1] / n) * mag, (f[2] / n) * mag];
}

/** Keys that stop the session at once. Escape works from anywhere, Space when not typing in a field. */
export function isEstopKey(e: { key: string; code?: string }, typingInField: boolean): boolean {
  if (e.key === "Escape") return true;
  if ((e.key === " " || e.code === "Space") && !typingInField) return true;
  return false;
}

/** HUD numbers from the game state. */
export function hud(g: GameState | null | undefined): { score: number; touched: number; missed: number; ballAge: number | null; mean: number | null; last: number | null } | null {
  if (!g || !g.enabled) return null;
  return { score: g.score, touched: g.score, missed: g.misses, ballAge: g.ball_age_s, mean: g.mean_time_to_target_s, last: g.last_time_to_target_s };
}

// ---- 3D view options ----

/** A WebGL renderer string of a software rasteriser (no GPU): SwiftShader, llvmpipe, softpipe, "Software". */
export function isSoftwareRenderer(renderer: string | null | undefined): boolean {
  return /swiftshader|llvmpipe|softpipe|software/i.test(renderer ?? "");
}

/** Scene updates per second the live page asks of the 3D view without a GPU (30 with one). */
export const VIEW3D_SOFTWARE_HZ = 15;
/** Pixel ratio of the 3D canvas without a GPU (fewer pixels to rasterise and read back on every frame). */
export const VIEW3D_SOFTWARE_DPR = 0.4;

/**
 * The query of the 3D view's websocket path (`hz`, `lang`: backend/viewer/server.py) and of its page (`fixedDpr`,
 * viser's). Without a GPU the view asks for fewer updates at a lower resolution, so that it leaves the
 * browser time for the controls and plots; with one, the pixel ratio is capped at 2.
 */
export function viewerOptions(o: { software: boolean; lang: string; devicePixelRatio: number }): { wsQuery: string; pageQuery: string } {
  const ws = new URLSearchParams({ lang: o.lang === "zh" ? "zh" : "en" });
  if (o.software) ws.set("hz", String(VIEW3D_SOFTWARE_HZ));
  const dpr = o.software ? VIEW3D_SOFTWARE_DPR : o.devicePixelRatio > 2 ? 2 : null;
  return { wsQuery: ws.toString(), pageQuery: dpr !== null ? `fixedDpr=${dpr}` : "" };
}
