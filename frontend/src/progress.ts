/**
 * Progress across sessions: turns `GET /patients/{id}/progress` (or, when it has nothing, the metrics stored
 * with each session of the history) into one series per metric over session dates. Pure: no DOM, no fetch.
 */
import type { SessionInfo } from "./api";
import { chartValue } from "./metricsView";

export interface ProgressPoint {
  session_id: string;
  /** ms since epoch */
  t: number;
  mode: string | null;
  metrics: Record<string, unknown>;
}

function asPoint(x: unknown): ProgressPoint | null {
  if (!x || typeof x !== "object") return null;
  const o = x as Record<string, unknown>;
  const metrics = (o.metrics && typeof o.metrics === "object" ? o.metrics : null) as Record<string, unknown> | null;
  const when = o.started_at ?? o.date ?? o.ended_at ?? o.created_at;
  const t = typeof when === "string" ? Date.parse(/[zZ]|[+-]\d\d:?\d\d$/.test(when) || !when.includes("T") ? when : when + "Z") : NaN;
  const id = o.session_id ?? o.id;
  if (!metrics || !Number.isFinite(t) || id === undefined) return null;
  return { session_id: String(id), t, mode: typeof o.mode === "string" ? o.mode : null, metrics };
}

/** Progress points, oldest first, from the progress response, else from the session list. */
export function progressPoints(progress: unknown, sessions: SessionInfo[] = []): ProgressPoint[] {
  let raw: unknown[] = [];
  if (Array.isArray(progress)) raw = progress;
  else if (progress && typeof progress === "object") {
    const p = progress as Record<string, unknown>;
    for (const k of ["sessions", "items", "points"]) if (Array.isArray(p[k])) raw = p[k] as unknown[];
  }
  let pts = raw.map(asPoint).filter((p): p is ProgressPoint => p !== null);
  if (!pts.length) pts = sessions.map(asPoint).filter((p): p is ProgressPoint => p !== null);
  return pts.sort((a, b) => a.t - b.t);
}

/** Metric keys that have at least one chartable value. */
export function chartableMetrics(points: ProgressPoint[], candidates: string[]): string[] {
  return candidates.filter((k) => points.some((p) => chartValue(k, p.metrics[k]) !== null));
}

/** [x (session index, 1-based), y] for one metric; sessions without it are gaps (null). */
export function seriesFor(points: ProgressPoint[], key: string): [number[], (number | null)[]] {
  return [points.map((_, i) => i + 1), points.map((p) => chartValue(key, p.metrics[key]))];
}
