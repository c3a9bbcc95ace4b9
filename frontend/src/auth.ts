/**
 * Who is signed in: the access token (kept in localStorage so that a second tab - a second live session, the
 * printable report - stays signed in) and the user it belongs to. The shared `api` client reads the token here.
 */
import { ApiClient, type User } from "./api";
import { createStore } from "./store";

const KEY = "exo.auth";

interface Saved {
  token: string;
  /** ms since epoch after which the token is no longer worth sending */
  expires_at: number | null;
}

function load(): Saved | null {
  try {
    const raw = localStorage.getItem(KEY);
    if (!raw) return null;
    const s = JSON.parse(raw) as Saved;
    if (!s.token || (s.expires_at && s.expires_at < Date.now())) return null;
    return s;
  } catch {
    return null;
  }
}

let saved: Saved | null = load();

export const currentUser = createStore<User | null>(null);
/** Set when a request came back 401: the sign-in page says why the user is there. */
export const signedOutReason = createStore<"expired" | null>(null);

export function token(): string | null {
  if (saved && saved.expires_at && saved.expires_at < Date.now()) saved = null;
  return saved?.token ?? null;
}

export function setToken(tok: string, expiresInS?: number): void {
  saved = { token: tok, expires_at: expiresInS ? Date.now() + expiresInS * 1000 : null };
  try {
    localStorage.setItem(KEY, JSON.stringify(saved));
  } catch {
    /* private mode: the token lives in memory only */
  }
}

export function signOut(reason: "expired" | null = null): void {
  saved = null;
  try {
    localStorage.removeItem(KEY);
  } catch {
    /* ignore */
  }
  signedOutReason.set(reason);
  currentUser.set(null);
}

export const api = new ApiClient({
  getToken: token,
  onUnauthorized: () => signOut("expired"),
});

/** Signs in and loads the user; throws ApiError (401 wrong login, 429/423 locked, 0 unreachable). */
export async function signIn(username: string, password: string): Promise<User> {
  const r = await api.login(username, password);
  setToken(r.access_token, r.expires_in);
  const me = await api.me();
  signedOutReason.set(null);
  currentUser.set(me);
  return me;
}

/** On page load: if a token is saved, find out whose it is (null when none or expired). */
export async function restore(): Promise<User | null> {
  if (!token()) return null;
  try {
    const me = await api.me();
    currentUser.set(me);
    return me;
  } catch {
    signOut(null);
    return null;
  }
}
