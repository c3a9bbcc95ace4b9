/** Sign-in page: username and password against POST /api/v1/auth/token. */
import { useState } from "preact/hooks";
import { ApiError } from "../api";
import { signedOutReason, signIn } from "../auth";
import { Notice } from "../components";
import { describeError, useT } from "../i18n";
import { useStore } from "../store";

export function SignIn() {
  const tt = useT();
  const reason = useStore(signedOutReason);
  const [username, setUsername] = useState("");
  const [password, setPassword] = useState("");
  const [busy, setBusy] = useState(false);
  const [error, setError] = useState<string | null>(null);

  async function submit(e: Event) {
    e.preventDefault();
    setBusy(true);
    setError(null);
    try {
      await signIn(username.trim(), password);
    } catch (err) {
      if (err instanceof ApiError && err.status === 401) setError(tt("wrong_login"));
      else if (err instanceof ApiError && (err.status === 423 || err.status === 429)) setError(tt("locked_login", { detail: err.serverText ?? "" }));
      else if (err instanceof ApiError && err.kind === "validation") setError(tt("wrong_login"));
      else setError(describeError(err));
    } finally {
      setBusy(false);
    }
  }

  return (
    <section class="page signin">
      <form class="card signin-card" onSubmit={submit} aria-labelledby="signin-title" noValidate>
        <h1 id="signin-title">{tt("sign_in")}</h1>
        {reason === "expired" ? <Notice kind="warn">{tt("session_expired")}</Notice> : null}
        <div class="field">
          <label for="signin-user">{tt("username")}</label>
          <input id="signin-user" name="username" autoComplete="username" value={username} onInput={(e) => setUsername(e.currentTarget.value)} required autoFocus />
        </div>
        <div class="field">
          <label for="signin-pass">{tt("password")}</label>
          <input id="signin-pass" name="password" type="password" autoComplete="current-password" value={password} onInput={(e) => setPassword(e.currentTarget.value)} required aria-describedby={error ? "signin-error" : undefined} />
        </div>
        {error ? (
          <div class="error" id="signin-error" role="alert">
            {error}
          </div>
        ) : null}
        <button type="submit" class="btn btn-primary" disabled={busy || !username || !password}>
          {busy ? tt("signing_in") : tt("sign_in")}
        </button>
        <p class="hint">{tt("demo_login_hint")}</p>
      </form>
    </section>
  );
}
