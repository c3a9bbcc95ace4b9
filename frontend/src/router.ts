/**
 * A small history-API router: patterns like "/patients/:id/plans", `navigate()`, and a hook giving the current
 * route. The backend answers every non-API path with index.html, so deep links and reloads work.
 */
import { useEffect, useState } from "preact/hooks";

export interface Match {
  pattern: string;
  params: Record<string, string>;
}

/** Matches `path` against `pattern` ("/a/:id/b"); returns the decoded params or null. */
export function matchPath(pattern: string, path: string): Record<string, string> | null {
  const pp = pattern.split("/").filter(Boolean);
  const sp = path.split("?")[0].split("/").filter(Boolean);
  if (pp.length !== sp.length) return null;
  const params: Record<string, string> = {};
  for (let i = 0; i < pp.length; i++) {
    if (pp[i].startsWith(":")) {
      try {
        params[pp[i].slice(1)] = decodeURIComponent(sp[i]);
      } catch {
        return null;
      }
    } else if (pp[i] !== sp[i]) return null;
  }
  return params;
}

/** The first pattern that matches, in order. */
export function resolve(patterns: string[], path: string): Match | null {
  for (const pattern of patterns) {
    const params = matchPath(pattern, path);
    if (params) return { pattern, params };
  }
  return null;
}

const listeners = new Set<() => void>();
let guard: ((to: string) => boolean) | null = null;

/** A page with unsaved edits can veto navigation (returns false to stay). */
export function setNavigationGuard(g: ((to: string) => boolean) | null): void {
  guard = g;
}

export function navigate(to: string, opts: { replace?: boolean } = {}): void {
  if (guard && !guard(to)) return;
  if (opts.replace) history.replaceState(null, "", to);
  else history.pushState(null, "", to);
  for (const l of [...listeners]) l();
  window.scrollTo?.(0, 0);
}

export function currentPath(): string {
  return window.location.pathname + window.location.search;
}

export function usePath(): string {
  const [path, setPath] = useState(currentPath());
  useEffect(() => {
    const on = () => setPath(currentPath());
    listeners.add(on);
    window.addEventListener("popstate", on);
    return () => {
      listeners.delete(on);
      window.removeEventListener("popstate", on);
    };
  }, []);
  return path;
}

/** Query parameters of the current URL. */
export function queryParam(name: string): string | null {
  return new URLSearchParams(window.location.search).get(name);
}

/** Click handler for in-app links: plain left clicks navigate without reload; others behave as links. */
export function linkClick(e: MouseEvent): void {
  if (e.defaultPrevented || e.button !== 0 || e.metaKey || e.ctrlKey || e.shiftKey || e.altKey) return;
  const a = (e.currentTarget as HTMLAnchorElement | null) ?? null;
  if (!a || a.target === "_blank") return;
  const href = a.getAttribute("href");
  if (!href || !href.startsWith("/") || href.startsWith("/api/")) return;
  e.preventDefault();
  navigate(href);
}
