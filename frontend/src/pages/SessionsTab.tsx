/** Session history of a patient with each session's key metrics, and the form that starts a new session. */
import { useEffect, useState } from "preact/hooks";
import type { Patient, Plan, SessionInfo } from "../api";
import { api } from "../auth";
import { ErrorBanner, Field, Link, serverIssues, Spinner, StateBadge } from "../components";
import { formatDateTime, formatDuration, formatRange, lang, useT, type Key } from "../i18n";
import { formatMetric, KEY_METRICS, metricLabel } from "../metricsView";
import { progressPoints } from "../progress";
import { navigate, queryParam } from "../router";
import { useStore } from "../store";
import { controllersFor, DEVICES, MODES, pick } from "./PlansTab";

/** Virtual patient profiles of sim/patient.py (the server names the valid ones in its 422 if this drifts). */
export const VP_PROFILES: { value: string; label: { en: string; zh: string } }[] = [
  { value: "moderate", label: { en: "Moderately impaired, tires over a session", zh: "中度受损，训练中逐渐疲劳" } },
  { value: "seed_fig10", label: { en: "Irregular effort with tremor and pauses (seed 001 Fig. 10)", zh: "用力不规则，伴震颤和停顿（文献 001 图 10）" } },
  { value: "weak_tremor", label: { en: "Weak, with a strong tremor", zh: "力弱，明显震颤" } },
  { value: "spastic", label: { en: "Spastic: resists fast motion", zh: "痉挛：抵抗快速运动" } },
  { value: "passive", label: { en: "Limp arm, carried by the robot", zh: "肢体松弛，由机器人带动" } },
]

const LIVE_STATES = ["created", "running", "paused"];

export function sessionDuration(s: SessionInfo): number | null {
  const m = s.metrics as Record<string, unknown> | null | undefined;
  if (m && typeof m.duration_s === "number") return m.duration_s;
  if (typeof s.duration_s === "number") return s.duration_s;
  const a = s.started_at ? Date.parse(s.started_at) : NaN;
  const b = s.ended_at ? Date.parse(String(s.ended_at)) : NaN;
  return Number.isFinite(a) && Number.isFinite(b) ? (b - a) / 1000 : null;
}

export function SessionsTab({ patient }: { patient: Patient }) {
  const tt = useT();
  const l = useStore(lang);
  const [sessions, setSessions] = useState<SessionInfo[] | null>(null);
  const [plans, setPlans] = useState<Plan[]>([]);
  const [error, setError] = useState<unknown>(null);
  const planParam = queryParam("plan");
  const [showForm, setShowForm] = useState(!!planParam);

  useEffect(() => {
    // the list carries the metrics stored at the end of each session; the progress route fills in any
    // the runtime could not compute (it computes them from the stored log), so merge its numbers in
    Promise.all([api.listSessions(patient.id, { limit: 200 }), api.progress(patient.id).catch(() => null)])
      .then(([page, prog]) => {
        const byId = new Map(progressPoints(prog).map((p) => [p.session_id, p.metrics]));
        setSessions(page.items.map((s) => (s.metrics || !byId.has(String(s.id)) ? s : { ...s, metrics: byId.get(String(s.id)) })));
      })
      .catch(setError);
    api
      .listPlans(patient.id)
      .then(setPlans)
      .catch(() => setPlans([]));
  }, [patient.id]);

  return (
    <div class="sessions">
      <div class="actions">
        <button type="button" class="btn btn-primary" onClick={() => setShowForm(true)} disabled={showForm}>
          {tt("new_session")}
        </button>
      </div>
      {showForm ? <NewSession patient={patient} plans={plans} initialPlan={planParam} onCancel={() => setShowForm(false)} /> : null}
      <ErrorBanner error={error} />
      {!sessions && !error ? <Spinner /> : null}
      {sessions && sessions.length === 0 ? <p class="empty">{tt("no_sessions")}</p> : null}
      {sessions && sessions.length > 0 ? (
        <div class="table-wrap">
          <table class="table sessions-table">
            <thead>
              <tr>
                <th scope="col">{tt("session")}</th>
                <th scope="col">{tt("f_started_at")}</th>
                <th scope="col">{tt("f_mode")}</th>
                <th scope="col">{tt("f_device")}</th>
                <th scope="col">{tt("f_state")}</th>
                <th scope="col">{tt("f_duration")}</th>
                {KEY_METRICS.filter((k) => k !== "duration_s").map((k) => (
                  <th scope="col" class="num">
                    {metricLabel(k, l)}
                  </th>
                ))}
                <th scope="col">
                  <span class="sr-only">{tt("open")}</span>
                </th>
              </tr>
            </thead>
            <tbody>
              {sessions.map((s) => {
                const m = (s.metrics ?? {}) as Record<string, unknown>;
                const live = LIVE_STATES.includes(s.state as string);
                return (
                  <tr key={s.id}>
                    <td class="mono">#{s.id}</td>
                    <td>{formatDateTime((s.started_at as string) ?? s.created_at)}</td>
                    <td>{tt(`mode_${s.mode}` as Key)}</td>
                    <td>{tt(`device_${s.device}` as Key)}</td>
                    <td>
                      <StateBadge state={String(s.state)} />
                    </td>
                    <td>{formatDuration(sessionDuration(s))}</td>
                    {KEY_METRICS.filter((k) => k !== "duration_s").map((k) => (
                      <td class="num">{formatMetric(k, m[k], l)}</td>
                    ))}
                    <td class="row-actions">
                      {live ? (
                        <Link href={`/sessions/${s.id}/live`} class="btn btn-small btn-primary">
                          {tt("live")}
                        </Link>
                      ) : (
                        <Link href={`/sessions/${s.id}/review`} class="btn btn-small">
                          {tt("review")}
                        </Link>
                      )}
                    </td>
                  </tr>
                );
              })}
            </tbody>
          </table>
        </div>
      ) : null}
    </div>
  );
}

function NewSession({ patient, plans, initialPlan, onCancel }: { patient: Patient; plans: Plan[]; initialPlan: string | null; onCancel: () => void }) {
  const tt = useT();
  const l = useStore(lang);
  const [planId, setPlanId] = useState(initialPlan ?? "");
  const plan = plans.find((p) => String(p.id) === planId) ?? null;
  const [device, setDevice] = useState("motor3");
  const [mode, setMode] = useState("active");
  const [vp, setVp] = useState("moderate");
  const [strength, setStrength] = useState("1");
  const [error, setError] = useState<unknown>(null);
  const [busy, setBusy] = useState(false);

  useEffect(() => {
    if (plan) {
      setDevice(plan.device);
      setMode(plan.mode);
    }
  }, [plan?.id]);

  const strengthValue = Number(strength.replace(",", "."));
  const strengthIssue = !vp || strength.trim() === "" ? null : !Number.isFinite(strengthValue) ? tt("v_number") : strengthValue < 0 || strengthValue > 5 ? tt("v_out_of_range", { range: formatRange(0, 5, "") }) : null;

  async function submit(e: Event) {
    e.preventDefault();
    if (strengthIssue) return;              // said next to the field; nothing silently replaced by a default
    setBusy(true);
    setError(null);
    try {
      const s = Number(strength.replace(",", "."));
      const body = {
        patient_id: patient.id,
        device,
        mode,
        ...(plan
          ? { plan_id: plan.id, controller: plan.controller ?? undefined, params: plan.params, trajectory: plan.trajectory }
          : { controller: controllersFor(mode, device)[0], trajectory: mode === "passive" ? { kind: "sine", frequency_hz: 0.1, amplitude_deg: 10, offset_deg: 20 } : { kind: "line" } }),
        virtual_patient: vp ? { profile: vp, ...(Number.isFinite(s) ? { strength: s } : {}) } : null,
      };
      const session = await api.createSession(body);
      navigate(`/sessions/${session.id}/live`);
    } catch (err) {
      setError(err);
    } finally {
      setBusy(false);
    }
  }

  return (
    <form class="card new-session" onSubmit={submit} noValidate aria-labelledby="new-session-title">
      <h2 id="new-session-title">{tt("new_session")}</h2>
      <ErrorBanner error={error} fieldLabels={{ plan_id: "", device: "", mode: "", "virtual_patient.profile": "", "virtual_patient.strength": "" }} />
      <div class="grid3">
        <Field label={tt("plan")} name="plan_id" errors={serverIssues(error, "plan_id")}>
          {({ id, describedBy }) => (
            <select id={id} aria-describedby={describedBy} value={planId} onChange={(e) => setPlanId(e.currentTarget.value)}>
              <option value="">{pick({ en: "No plan: choose the device and mode here", zh: "不用方案：在此选择设备和模式" })}</option>
              {plans.map((p) => (
                <option value={String(p.id)}>
                  {tt("plan")} {p.id}: {tt(`mode_${p.mode}` as Key)} · {tt(`device_${p.device}` as Key)}
                </option>
              ))}
            </select>
          )}
        </Field>
        <Field label={tt("f_device")} name="device" errors={serverIssues(error, "device")}>
          {({ id, describedBy }) => (
            <select id={id} aria-describedby={describedBy} value={device} disabled={!!plan} onChange={(e) => setDevice(e.currentTarget.value)}>
              {DEVICES.map((d) => (
                <option value={d}>{tt(`device_${d}` as Key)}</option>
              ))}
            </select>
          )}
        </Field>
        <Field label={tt("f_mode")} name="mode" errors={serverIssues(error, "mode")} hint={tt(`mode_${mode}_help` as Key)}>
          {({ id, describedBy }) => (
            <select id={id} aria-describedby={describedBy} value={mode} disabled={!!plan} onChange={(e) => setMode(e.currentTarget.value)}>
              {MODES.map((m) => (
                <option value={m}>{tt(`mode_${m}` as Key)}</option>
              ))}
            </select>
          )}
        </Field>
        <Field label={tt("virtual_patient")} name="virtual_patient.profile" errors={serverIssues(error, "virtual_patient.profile").concat(serverIssues(error, "virtual_patient"))}>
          {({ id, describedBy }) => (
            <select id={id} aria-describedby={describedBy} value={vp} onChange={(e) => setVp(e.currentTarget.value)}>
              {VP_PROFILES.map((p) => (
                <option value={p.value}>{p.label[l]}</option>
              ))}
              <option value="">{tt("vp_none")}</option>
            </select>
          )}
        </Field>
        {vp ? (
          <Field label={tt("vp_strength")} name="virtual_patient.strength" errors={[...(strengthIssue ? [strengthIssue] : []), ...serverIssues(error, "virtual_patient.strength")]} hint={`${pick({ en: "times the profile's effort (1 = as the profile describes)", zh: "相对该类型用力的倍数（1 = 按类型描述）" })} · ${tt("valid_range", { range: formatRange(0, 5, "") })}`}>
            {({ id, describedBy, invalid }) => <input id={id} aria-describedby={describedBy} aria-invalid={invalid || undefined} inputMode="decimal" value={strength} onInput={(e) => setStrength(e.currentTarget.value)} />}
          </Field>
        ) : null}
      </div>
      <div class="actions">
        <button type="submit" class="btn btn-primary" disabled={busy}>
          {busy ? tt("saving") : tt("create_and_open")}
        </button>
        <button type="button" class="btn" onClick={onCancel}>
          {tt("cancel")}
        </button>
      </div>
    </form>
  );
}
