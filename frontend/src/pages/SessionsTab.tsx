/**
 * Session history of a patient: each session's plan, state, why it ended (in words: who, which guard, the
 * value), key metrics, and Cancel for one created and never started; and the form that starts a new session
 * (from a plan, `plan_id`, or with the device and mode chosen here).
 */
import { useEffect, useState } from "preact/hooks";
import type { Patient, Plan, SessionCreate, SessionInfo } from "../api";
import { api, currentUser } from "../auth";
import { ErrorBanner, Field, Link, serverIssues, Spinner, StateBadge } from "../components";
import { formatDateTime, formatDuration, formatRange, lang, useT, type Key } from "../i18n";
import { controllersFor, deviceMeta, deviceNames, metaError, modeNames, sessionEnded, trajectoryKinds, useMeta } from "../meta";
import { formatMetric, KEY_METRICS, metricLabel } from "../metricsView";
import { progressPoints } from "../progress";
import { navigate, queryParam } from "../router";
import { deviceText, endReasonText, plannedMinutes, planHeadText, planNumbers } from "../sessionText";
import { narrowIssues, parseDecimal, strengthIssue, VP_PROFILES, VP_STRENGTH } from "../sessionForm";
import { useStore } from "../store";
import { pick } from "./PlansTab";
import { ClinicalFields, type ClinicalValues } from "./ClinicalFields";
import { guidancePresets, presetInForce, turnsGuidanceOff } from "../clinical";
import { defaultsFor, paramMeta } from "../meta";
import { valueText } from "../sessionText";
import { AdaptationFields } from "./AdaptationFields";
import { aanFromForm, aanIssueText, aanText, aanToForm, type AanForm } from "../adaptation";
import { NewAssessment } from "./NewAssessment";

export { VP_PROFILES };

/** How long it ran: the metrics' duration, the dose's running time, or start to end. */
export function sessionDuration(s: SessionInfo): number | null {
  const m = s.metrics as Record<string, unknown> | null | undefined;
  if (m && typeof m.duration_s === "number") return m.duration_s;
  const ran = (s.dose as Record<string, unknown> | null | undefined)?.running_s;
  if (typeof ran === "number") return ran;
  const a = s.started_at ? Date.parse(s.started_at) : NaN;
  const b = s.ended_at ? Date.parse(String(s.ended_at)) : NaN;
  return Number.isFinite(a) && Number.isFinite(b) ? (b - a) / 1000 : null;
}

/** The session's end reason in words for its device and plan (null while it has not ended). */
export function sessionEndText(s: SessionInfo, plan: Plan | null | undefined, me: number | string | undefined): string | null {
  return endReasonText(s, { me, jointNames: deviceMeta(s.device)?.joint_names ?? [], plannedMin: plannedMinutes(s, plan) });
}

export function SessionsTab({ patient }: { patient: Patient }) {
  const tt = useT();
  const l = useStore(lang);
  const me = useStore(currentUser)?.id;
  const meta = useMeta();
  const failed = useStore(metaError);
  const [sessions, setSessions] = useState<SessionInfo[] | null>(null);
  const [plans, setPlans] = useState<Plan[]>([]);
  const [error, setError] = useState<unknown>(null);
  const [rowError, setRowError] = useState<unknown>(null);
  const [cancelling, setCancelling] = useState<number | null>(null);
  const planParam = queryParam("plan");
  const [showForm, setShowForm] = useState(!!planParam);
  const [showAssess, setShowAssess] = useState(false);

  const load = () =>
    // the list carries the metrics stored at the end of each session; the progress route fills in any
    // the runtime could not compute (it computes them from the stored log), so merge its numbers in
    Promise.all([api.listSessions(patient.id, { limit: 200 }), api.progress(patient.id).catch(() => null)])
      .then(([page, prog]) => {
        const byId = new Map(progressPoints(prog).map((p) => [p.session_id, p.metrics]));
        setSessions(page.items.map((s) => (s.metrics || !byId.has(String(s.id)) ? s : { ...s, metrics: byId.get(String(s.id)) })));
      })
      .catch(setError);
  useEffect(() => {
    load();
    api
      .listPlans(patient.id, { include_archived: true }) // the history names archived plans too
      .then(setPlans)
      .catch(() => setPlans([]));
    // eslint-disable-next-line react-hooks/exhaustive-deps -- loaded once per patient; load() reads the props of this render
  }, [patient.id]);

  async function cancel(s: SessionInfo) {
    if (!confirm(tt("confirm_cancel_session", { id: s.id }))) return;
    setCancelling(s.id);
    setRowError(null);
    try {
      const done = await api.action(s.id, "cancel");
      setSessions((old) => (old ? old.map((x) => (x.id === s.id ? done : x)) : old));
    } catch (e) {
      setRowError(e);
    } finally {
      setCancelling(null);
    }
  }

  const numbers = planNumbers(plans);
  const planOf = (s: SessionInfo) => plans.find((p) => p.id === s.plan_id) ?? null;

  return (
    <div class="sessions">
      <div class="actions">
        <button type="button" class="btn btn-primary" onClick={() => setShowForm(true)} disabled={showForm || showAssess || !meta}>
          {tt("new_session")}
        </button>{" "}
        <button type="button" class="btn" onClick={() => setShowAssess(true)} disabled={showForm || showAssess || !meta} data-testid="new-assessment">
          {tt("new_assessment")}
        </button>
      </div>
      {showForm && meta ? <NewSession patient={patient} plans={plans.filter((p) => !p.archived)} initialPlan={planParam} onCancel={() => setShowForm(false)} /> : null}
      {showAssess && meta ? <NewAssessment patient={patient} onCancel={() => setShowAssess(false)} /> : null}
      <ErrorBanner error={error ?? (meta ? null : failed)} />
      <ErrorBanner error={rowError} />
      {!sessions && !error ? <Spinner /> : null}
      {sessions && sessions.length === 0 ? <p class="empty">{tt("no_sessions")}</p> : null}
      {sessions && sessions.length > 0 ? (
        <div class="table-wrap">
          <table class="table sessions-table">
            <thead>
              <tr>
                <th scope="col">{tt("session")}</th>
                <th scope="col">{tt("f_started_at")}</th>
                <th scope="col">{tt("f_plan")}</th>
                <th scope="col">{tt("f_mode")}</th>
                <th scope="col">{tt("f_state")}</th>
                <th scope="col" style={{ minWidth: "16rem" }}>
                  {tt("end_reason_label")}
                </th>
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
                const ended = sessionEnded(s);
                const plan = planOf(s);
                const why = sessionEndText(s, plan, me);
                return (
                  <tr key={s.id} data-session-id={s.id}>
                    <td class="mono">#{s.id}</td>
                    <td>{formatDateTime(s.started_at ?? s.created_at)}</td>
                    <td>{s.kind === "assessment" && s.protocol ? <span data-testid="session-assessment">{tt("as_title", { p: tt(`as_${s.protocol}` as Key) })}</span> : plan ? tt("plan_n", { n: numbers.get(plan.id) ?? plan.id }) : s.plan_id ? tt("plan_n", { n: s.plan_id }) : <span class="muted">{tt("no_plan")}</span>}</td>
                    <td>
                      {tt(`mode_${s.mode}` as Key)}
                      <div class="small muted">{deviceText(s.device)}</div>
                    </td>
                    <td>
                      <StateBadge state={String(s.state)} />
                    </td>
                    <td class={`end-reason-cell reason-${s.end_reason ?? "none"}`}>
                      {why ? (
                        <span data-testid="end-reason" data-reason={s.end_reason ?? ""}>
                          {why}
                        </span>
                      ) : null}
                    </td>
                    <td>{ended || s.started_at ? formatDuration(sessionDuration(s)) : tt("not_set")}</td>
                    {s.kind === "assessment" ? (
                      // an assessment runs no training path and no game: its results are the protocol's
                      <td colSpan={KEY_METRICS.length - 1} class="small muted" data-testid="assessment-metrics-note">
                        {tt("as_results_elsewhere")}
                      </td>
                    ) : (
                      KEY_METRICS.filter((k) => k !== "duration_s").map((k) => <td class="num">{formatMetric(k, m[k], l)}</td>)
                    )}
                    <td class="row-actions">
                      {s.state === "created" ? (
                        <>
                          <Link href={`/sessions/${s.id}/live`} class="btn btn-small btn-primary">
                            {tt("live")}
                          </Link>{" "}
                          <button type="button" class="btn btn-small" onClick={() => cancel(s)} disabled={cancelling === s.id} title={tt("cancel_session_title", { id: s.id })} data-testid="cancel-session">
                            {tt("cancel_session")}
                          </button>
                        </>
                      ) : !ended ? (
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
  const devices = deviceNames();
  const modes = modeNames();
  const [planId, setPlanId] = useState(initialPlan ?? "");
  const plan = plans.find((p) => String(p.id) === planId) ?? null;
  const [device, setDevice] = useState(devices.includes("motor3") ? "motor3" : devices[0]);
  const [mode, setMode] = useState(modes.includes("active") ? "active" : modes[0]);
  const [vp, setVp] = useState("moderate");
  const [strength, setStrength] = useState("1");
  const [error, setError] = useState<unknown>(null);
  const [busy, setBusy] = useState(false);
  const [clinical, setClinical] = useState<ClinicalValues>({ guidance: "", support_pct: "", resistance_n: "" });
  const [clinicalIssues, setClinicalIssues] = useState<Record<string, string>>({});
  const [aan, setAan] = useState<AanForm>(() => aanToForm(null, null));
  const [aanIssues, setAanIssues] = useState<Record<string, string>>({});
  const numbers = planNumbers(plans);

  useEffect(() => {
    if (plan) {
      setDevice(plan.device);
      setMode(plan.mode);
    }
    // eslint-disable-next-line react-hooks/exhaustive-deps -- a new plan chosen sets the form, not every render of it
  }, [plan?.id]);

  const sIssue = strengthIssue(vp, strength);
  const strengthText = sIssue === "number" ? tt("v_number") : sIssue === "range" ? tt("v_out_of_range", { range: formatRange(VP_STRENGTH.min, VP_STRENGTH.max, "") }) : null;

  /** Without a plan: a joint trajectory for the passive mode (it tracks joint angles), a reach otherwise. */
  function defaultTrajectory(m: string): Record<string, unknown> {
    const kinds = trajectoryKinds();
    if (m === "passive" && kinds.joint.includes("sine")) return { kind: "sine", frequency_hz: 0.1, amplitude_deg: 10, offset_deg: 20 };
    return { kind: kinds.cartesian[0] ?? "line" };
  }

  // what this session's settings start from: the plan's, or the mode's defaults for the device
  const ctrl = plan ? plan.controller : controllersFor(mode, device)[0];
  const baseParams: Record<string, unknown> = { ...defaultsFor(mode, ctrl, device), ...(plan?.params ?? {}) };
  const basePreset = presetInForce(guidancePresets(mode, ctrl, device), baseParams);
  const inherit = plan
    ? pick({ en: "As in the plan", zh: "按方案" }) + (basePreset ? ` (${tt(`guidance_${basePreset.name}` as Key)})` : typeof baseParams.K1 === "number" ? ` (K₁ ${valueText(baseParams.K1)} N/m)` : "")
    : basePreset
      ? tt("guidance_default", { preset: tt(`guidance_${basePreset.name}` as Key) })
      : tt("controller_default");

  /** The session's own settings over the plan's or the mode's (the clinical fields), or the issues with them. */
  function clinicalParams(clinical: ClinicalValues): { params: Record<string, number>; issues: Record<string, string> } {
    const params: Record<string, number> = {};
    const issues: Record<string, string> = {};
    const preset = guidancePresets(mode, ctrl, device).find((p) => p.name === clinical.guidance);
    if (preset) Object.assign(params, preset.params);
    for (const [name, raw] of [["support_pct", clinical.support_pct], ["resistance_n", clinical.resistance_n]] as const) {
      if (!raw.trim() || (name === "resistance_n" && mode !== "resistance") || (name === "support_pct" && mode === "passive")) continue;
      const pm = paramMeta(name);
      const v = parseDecimal(raw);
      if (!Number.isFinite(v)) issues[`params.${name}`] = tt("v_number");
      else if (pm && (v < pm.min || v > pm.max)) issues[`params.${name}`] = tt("v_out_of_range", { range: formatRange(pm.min, pm.max, name === "support_pct" ? "%" : "N") });
      else params[name] = v;
    }
    return { params, issues };
  }

  async function submit(e: Event) {
    e.preventDefault();
    if (sIssue) return; // said next to the field; nothing silently replaced by a default
    const own = clinicalParams(clinical);
    setClinicalIssues(own.issues);
    // assist-as-needed for a session without a plan (a plan's own is taken by the server)
    const a = aanFromForm(!plan && mode !== "passive" ? aan : { ...aan, on: false }, null);
    setAanIssues(Object.fromEntries(Object.entries(a.issues).map(([k, v]) => [k, aanIssueText(v)])));
    if (Object.keys(own.issues).length || Object.keys(a.issues).length) return;
    if (turnsGuidanceOff(own.params, baseParams) && !confirm(tt("k1_zero_confirm"))) return;
    setBusy(true);
    setError(null);
    try {
      const s = parseDecimal(strength);
      const virtual_patient = vp ? { profile: vp, ...(Number.isFinite(s) ? { strength: s } : {}) } : null;
      // with a plan the server takes its device, mode, controller, gains, trajectory and minutes per session
      const params = Object.keys(own.params).length ? { params: own.params } : {};
      const body = (plan
        ? { patient_id: patient.id, plan_id: plan.id, virtual_patient, ...params }
        : { patient_id: patient.id, device, mode, controller: controllersFor(mode, device)[0], trajectory: defaultTrajectory(mode), virtual_patient, ...params, ...(a.adaptation ? { adaptation: a.adaptation, game: a.game } : {}) }) as SessionCreate;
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
                  {tt("plan_n", { n: numbers.get(p.id) ?? p.id })}: {planHeadText(p, l)}
                </option>
              ))}
            </select>
          )}
        </Field>
        <Field label={tt("f_device")} name="device" errors={serverIssues(error, "device")}>
          {({ id, describedBy }) => (
            <select id={id} aria-describedby={describedBy} value={device} disabled={!!plan} onChange={(e) => setDevice(e.currentTarget.value)}>
              {devices.map((d) => (
                <option value={d}>{deviceText(d, l)}</option>
              ))}
            </select>
          )}
        </Field>
        <Field label={tt("f_mode")} name="mode" errors={serverIssues(error, "mode")} hint={tt(`mode_${mode}_help` as Key)}>
          {({ id, describedBy }) => (
            <select id={id} aria-describedby={describedBy} value={mode} disabled={!!plan} onChange={(e) => setMode(e.currentTarget.value)}>
              {modes.map((m) => (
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
          <Field label={tt("vp_strength")} name="virtual_patient.strength" errors={[...(strengthText ? [strengthText] : []), ...serverIssues(error, "virtual_patient.strength")]} hint={`${pick({ en: "times the profile's effort (1 = as the profile describes)", zh: "相对该类型用力的倍数（1 = 按类型描述）" })} · ${tt("valid_range", { range: formatRange(VP_STRENGTH.min, VP_STRENGTH.max, "") })}`}>
            {({ id, describedBy, invalid }) => <input id={id} aria-describedby={describedBy} aria-invalid={invalid || undefined} inputMode="decimal" value={strength} onInput={(e) => setStrength(e.currentTarget.value)} />}
          </Field>
        ) : null}
      </div>
      <ClinicalFields
        patientId={patient.id}
        device={device}
        mode={mode}
        controller={ctrl ?? null}
        values={clinical}
        onChange={(v) => {
          setClinical(v);
          // an issue goes as soon as its field is fixed
          if (Object.keys(clinicalIssues).length) setClinicalIssues((old) => narrowIssues(old, clinicalParams(v).issues));
        }}
        errors={(f) => [...(clinicalIssues[f] ? [clinicalIssues[f]] : []), ...serverIssues(error, f)]}
        inherit={inherit}
        resistanceDefault={valueText(baseParams.resistance_n)}
      />
      {plan?.adaptation ? (
        <p class="hint" data-testid="new-session-adaptation">
          {aanText(plan.adaptation, plan.game, l)}
        </p>
      ) : !plan && mode !== "passive" ? (
        <AdaptationFields value={aan} onChange={setAan} errors={(f) => [...(aanIssues[f] ? [aanIssues[f]] : []), ...serverIssues(error, f)]} />
      ) : null}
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
