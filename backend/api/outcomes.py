"""Outcome routes: what a therapist takes away from a session and what another system can read.

- `GET /api/v1/sessions/{id}/fhir`: the session as a FHIR R4 Bundle (`backend.exports.fhir`), `application/fhir+json`.
- `GET /api/v1/sessions/{id}/report?lang=en|zh-CN&tz=Area/City`: the printable report page (`backend.exports.report`),
  HTML, in the UI's language (an unknown `lang` is a 422 naming it). Times are shown in the zone `tz` (an IANA
  name; the web app passes the browser's), else in the server's own zone (`TZ`, else /etc/localtime, else UTC).
  It needs the bearer token like every route: the web app fetches it and opens the HTML (self-contained:
  inline SVG, inline CSS).
- `GET /api/v1/sessions/{id}/metrics`: the session's outcome metrics with the metric definitions.
- `GET /api/v1/patients/{id}/progress?mode=&device=`: the metrics of the patient's ended sessions, oldest first,
  with each session's date, plan, end reason and dose, the patient's plans (their targets) and clinical scales.
- `GET /api/v1/patients/{id}/summary?from=&to=&lang=&tz=`: the printable multi-session summary of a date range
  (`backend.exports.summary`), HTML like the report.

Metrics are computed once, when a session ends (the session runtime calls `outcomes.metrics.compute_session_metrics`
and stores the result in `session.metrics`); a session that ended without them (an interrupted one, or one
from before metrics existed) gets them computed here from its stored samples and events, and stored.
Scoping is the patients API's: a session of another therapist's patient answers 404. Every export writes an
audit entry.

Imports the backbone (`backend.api.deps`, `backend.core.models`; `backend.api.patients.get_patient_for` when a route
runs, since `backend.api` includes this router) and the outcome modules; never the session runtime (the chunk format is the model's, decoded here).
"""

from __future__ import annotations

import datetime as dt
import logging
import os
from collections.abc import Sequence
from typing import Annotated, Any, Literal
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import numpy as np
from fastapi import APIRouter, HTTPException, Path, Query, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse
from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from backend.api.deps import CurrentUser, SessionDep
from backend.core import audit
from backend.core.models import (
    SESSION_FINAL_STATES,
    Assessment,
    SessionEvent,
    SessionSampleChunk,
    TrainingPlan,
    TrainingSession,
    User,
)
from backend.exports import fhir, report
from backend.exports.assessments import is_assessment
from backend.runtime.dose import store_dose
from backend.runtime.samples import decode_chunk
from backend.schemas.common import MAX_ID, ErrorResponse
from outcomes.metrics import METRIC_SIGNALS, METRICS, compute_session_metrics, metrics_window

# backend.api includes this router, so nothing from backend.api is imported at module level (a circle)
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorResponse, "description": "missing, malformed or expired token"},
    404: {"model": ErrorResponse, "description": "no such record (or not yours)"},
}
router = APIRouter(tags=["outcomes"], responses=ERROR_RESPONSES)
log = logging.getLogger("exorehab.outcomes")

SessionId = Annotated[int, Path(ge=1, le=MAX_ID, description="session id")]
PatientId = Annotated[int, Path(ge=1, le=MAX_ID, description="patient id")]


def get_patient_for(db: Session, user: User, patient_id: int):
    """The patients API's scoping (404 for another therapist's patient)."""
    from backend.api.patients import get_patient_for as scoped

    return scoped(db, user, patient_id)


ACTUATOR_KIND = {"pam3": "valve_voltage", "motor5": "motor_torque", "motor3": "motor_torque"}
JOINT_LABELS = {
    "pam3": ["shoulder abduction", "shoulder flexion", "elbow flexion"],
    "motor5": ["shoulder abduction", "shoulder flexion", "elbow flexion", "wrist pronation", "wrist flexion"],
    "motor3": ["shoulder abduction", "shoulder flexion", "elbow flexion"],
}
CONTROL_PERIOD_S = 0.001


def get_session_for(db: Session, user: User, session_id: int) -> TrainingSession:
    """The session if `user` may see its patient, else 404."""
    row = db.get(TrainingSession, session_id)
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"session {session_id} not found")
    try:
        get_patient_for(db, user, row.patient_id)
    except HTTPException:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"session {session_id} not found") from None
    return row


METRICS_MAX_ROWS = 300_000  # 5 min at 1 kHz; longer logs are block-averaged for the metrics (memory)
REPORT_POINTS = 3000  # samples per column the report's plots need at most


def _wanted(name: str, prefixes: tuple[str, ...] | None) -> bool:
    if prefixes is None:
        return True
    base = name.rsplit("_", 1)[0] if name.rsplit("_", 1)[-1].isdigit() else name
    return name in prefixes or base in prefixes


def load_samples(
    db: Session,
    session_id: int,
    columns: tuple[str, ...] | None = None,
    decimate: int = 1,
    group_vectors: bool = False,
    block_mean: int = 1,
) -> dict[str, np.ndarray]:
    """The samples of a session as {column: (N,) float64}, chunks concatenated in `seq` order.

    columns: names or vector prefixes to keep (`"q"` keeps q_0, q_1, ...; None: all); decimate: keep every
    n-th sample of the whole log; block_mean: instead, the mean of every block of that many samples (an
    anti-alias filter before the rate drops); group_vectors: vector signals as one (N, k) view under their
    prefix (`"q"`) instead of columns. Chunks are decoded one at a time into one preallocated array, so
    memory is what is kept. A chunk whose columns differ from the first chunk's is aligned by name."""
    total = sample_count(db, session_id)
    chunks = db.execute(
        select(
            SessionSampleChunk.n_samples,
            SessionSampleChunk.columns,
            SessionSampleChunk.compression,
            SessionSampleChunk.payload,
        )
        .where(SessionSampleChunk.session_id == session_id)
        .order_by(SessionSampleChunk.seq)
        .execution_options(yield_per=16)
    )  # stream the payloads, not all at once
    names: list[str] | None = None
    data = np.zeros((0, 0))
    carry = np.zeros((0, 0))
    index0 = row = 0

    def put(block: np.ndarray) -> None:
        nonlocal row
        take = min(len(block), len(data) - row)
        data[row : row + take] = block[:take]
        row += take

    for n, cols, compression, payload in chunks:
        if names is None:
            names = [c for c in cols if _wanted(c, columns)]
            step = max(decimate, block_mean)
            data = np.full((-(-total // step) + 1, len(names)), np.nan)
            carry = np.zeros((0, len(names)))
        sel = _aligned(decode_chunk(payload, n, len(cols), compression), n, cols, names)
        if block_mean > 1:
            sel = np.concatenate([carry, sel]) if len(carry) else sel
            nb = len(sel) // block_mean
            put(sel[: nb * block_mean].reshape(nb, block_mean, -1).mean(axis=1))
            carry = sel[nb * block_mean :].copy()
        else:
            first = (-index0) % decimate  # keep global sample indices 0, d, 2d, ...
            put(sel[first::decimate])
        index0 += n
    if block_mean > 1 and len(carry):
        put(carry.mean(axis=0, keepdims=True))
    if not names:
        return {}
    return _by_signal(data[:row], names, group_vectors)


def _aligned(arr: np.ndarray, n: int, cols: Sequence[str], names: list[str]) -> np.ndarray:
    """A chunk's n rows with the columns `names` in that order (NaN for one the chunk does not have)."""
    if list(cols) == names:
        return arr
    pos = {c: j for j, c in enumerate(cols)}
    sel = np.full((n, len(names)), np.nan)
    for k, name in enumerate(names):
        if name in pos:
            sel[:, k] = arr[:, pos[name]]
    return sel


def _by_signal(data: np.ndarray, names: list[str], group_vectors: bool) -> dict[str, np.ndarray]:
    """{column: (N,)} of the rows `data` (columns `names`); with group_vectors, a vector signal name_0,
    name_1, ... as one (N, k) array under `name` (a view when its columns are contiguous)."""
    out: dict[str, np.ndarray] = {}
    pos = {name: k for k, name in enumerate(names)}
    grouped: set[str] = set()
    if group_vectors:
        for name in names:
            base, _, idx = name.rpartition("_")
            if idx != "0" or not base:
                continue
            ks: list[int] = []
            while f"{base}_{len(ks)}" in pos:
                ks.append(pos[f"{base}_{len(ks)}"])
            contiguous = ks == list(range(ks[0], ks[0] + len(ks)))
            out[base] = (
                data[:, ks[0] : ks[0] + len(ks)] if contiguous else data[:, ks]
            )  # a view when it can be
            grouped.update(f"{base}_{i}" for i in range(len(ks)))
    for name in names:
        if name not in grouped:
            out[name] = data[:, pos[name]]
    return out


REPORT_MAX_CHUNKS = 400  # chunks the report's plots decode at most (every k-th of a long log)


def load_plot_samples(db: Session, session_id: int, points: int = REPORT_POINTS) -> dict[str, np.ndarray]:
    """About `points` samples spread over the whole log, for plots: a long log is read every k-th chunk (at most
    REPORT_MAX_CHUNKS decoded) and a few evenly spaced rows are taken from each, so that a 30-minute session
    costs what a short one does. Columns as `load_samples` gives them."""
    n_chunks = int(db.scalar(select(func.count()).where(SessionSampleChunk.session_id == session_id)) or 0)
    if n_chunks == 0:
        return {}
    k = -(-n_chunks // REPORT_MAX_CHUNKS)
    per_chunk = max(1, -(-points // -(-n_chunks // k)))
    rows = db.execute(
        select(
            SessionSampleChunk.n_samples,
            SessionSampleChunk.columns,
            SessionSampleChunk.compression,
            SessionSampleChunk.payload,
        )
        .where(SessionSampleChunk.session_id == session_id, SessionSampleChunk.seq % k == 0)
        .order_by(SessionSampleChunk.seq)
        .execution_options(yield_per=16)
    )
    names: list[str] | None = None
    blocks = []
    for n, cols, compression, payload in rows:
        arr = decode_chunk(payload, n, len(cols), compression)
        if names is None:
            names = list(cols)
        if list(cols) != names:
            pos = {c: j for j, c in enumerate(cols)}
            arr = np.stack([arr[:, pos[c]] if c in pos else np.full(n, np.nan) for c in names], axis=1)
        step = max(1, n // per_chunk)
        blocks.append(arr[::step].copy())
    if not blocks or names is None:
        return {}
    data = np.concatenate(blocks)
    return {c: data[:, j] for j, c in enumerate(names)}


def sample_count(db: Session, session_id: int) -> int:
    return int(
        db.scalar(
            select(func.coalesce(func.sum(SessionSampleChunk.n_samples), 0)).where(
                SessionSampleChunk.session_id == session_id
            )
        )
        or 0
    )


def event_dicts(db: Session, session_id: int) -> list[dict[str, Any]]:
    rows = db.scalars(
        select(SessionEvent).where(SessionEvent.session_id == session_id).order_by(SessionEvent.seq)
    ).all()
    return [
        {
            "seq": r.seq,
            "t_s": r.t_s,
            "kind": r.kind,
            "message": r.message,
            "data": r.data or {},
            "user_id": r.user_id,
            "created_at": r.created_at,
        }
        for r in rows
    ]


def joint_names(device: str | None, dof: int | None = None) -> list[str]:
    names = list(JOINT_LABELS.get(device or "", []))
    if dof is not None and len(names) != dof:
        names = [f"joint {i}" for i in range(dof)]
    return names


def compute_for(db: Session, row: TrainingSession) -> dict[str, Any]:
    """Outcome metrics of a session from what is stored (samples and events)."""
    # a long log is averaged in blocks first, so that memory stays bounded (METRICS_MAX_ROWS rows)
    block = max(1, -(-sample_count(db, row.id) // METRICS_MAX_ROWS))
    samples = load_samples(db, row.id, METRIC_SIGNALS, group_vectors=True, block_mean=block)
    config = row.config or {}
    facts = config.get("facts") or {}  # what the session API learnt when it built the session
    dt = float(config.get("dt_s") or CONTROL_PERIOD_S) * block
    dof = samples["q"].shape[1] if samples.get("q") is not None else 0
    names = facts.get("joint_names") or JOINT_LABELS.get(row.device)
    if names is not None and dof and len(names) != dof:
        names = None
    events = event_dicts(db, row.id)
    # the metric window: session time t >= the spec's metrics_from_s (0: the whole log), said in the metrics
    t_from = float(config.get("metrics_from_s") or 0.0)
    t = samples.get("t_s")
    t_end = float(t[-1]) + dt if t is not None and len(t) else 0.0
    if t is not None:
        samples, events = metrics_window(samples, events, t_from)
    metrics = compute_session_metrics(
        samples,
        events,
        dt,
        joint_names=names,
        actuator_kind=facts.get("actuator_kind") or ACTUATOR_KIND.get(row.device),
    )
    metrics["samples_per_row"] = block
    metrics["window_s"] = [t_from, max(t_end, t_from)]
    return metrics


def store_metrics(sessionmaker, session_id: int) -> dict[str, Any] | None:
    """Compute and store a session's outcome metrics (for the session runtime, once the log is complete).

    Never raises: a failure is logged and leaves `metrics` None, to be computed on the next read."""
    try:
        with sessionmaker() as db:
            row = db.get(TrainingSession, session_id)
            if row is None:
                return None
            row.metrics = compute_for(db, row)
            store_dose(db, row, row.metrics)
            db.commit()
            return row.metrics
    except Exception:  # metrics must never take the runtime down
        log.exception("outcome metrics of session %s failed", session_id)
        return None


def ensure_metrics(
    db: Session, row: TrainingSession, request: Request | None = None
) -> dict[str, Any] | None:
    """The stored metrics; computed and stored first for an ended session that has none. While the session's
    process is still alive (its last chunk may be unwritten) nothing is computed: the runtime stores the
    metrics when the process has gone."""
    if row.metrics is None and row.state in SESSION_FINAL_STATES:
        mgr = getattr(request.app.state, "session_manager", None) if request is not None else None
        if mgr is not None and mgr.is_live(row.id):
            return None
        row.metrics = compute_for(db, row)
        if row.dose is None:
            store_dose(db, row, row.metrics)
        db.commit()
    return row.metrics


@router.get(
    "/sessions/{session_id}/fhir",
    response_model=None,
    responses={
        200: {
            "content": {"application/fhir+json": {"schema": {"type": "object"}}},
            "description": "a FHIR R4 Bundle (type collection)",
        }
    },
)
def session_fhir(session_id: SessionId, request: Request, db: SessionDep, user: CurrentUser) -> JSONResponse:
    """The session as a FHIR R4 Bundle: Patient, Practitioner, Device, Procedure, metric Observations; an
    assessment session's Procedure is coded as its protocol's assessment and its result is one more Observation."""
    row = get_session_for(db, user, session_id)
    metrics = ensure_metrics(db, row, request)
    patient = get_patient_for(db, user, row.patient_id)
    therapist = db.get(User, row.therapist_id)
    assessment, _ = assessment_history(db, row, request)
    bundle = fhir.session_bundle(patient, therapist, row, metrics, assessment)
    audit.record(db, user, "session.export_fhir", "session", row.id, patient_id=row.patient_id)
    db.commit()
    return JSONResponse(bundle, media_type="application/fhir+json")


@router.get("/sessions/{session_id}/metrics")
def session_metrics(
    session_id: SessionId, request: Request, db: SessionDep, user: CurrentUser
) -> dict[str, Any]:
    """The session's outcome metrics (None until it ends) and what each one means."""
    row = get_session_for(db, user, session_id)
    metrics = ensure_metrics(db, row, request)
    return {"session_id": row.id, "state": row.state, "metrics": metrics, "definitions": _definitions()}


# default (JSON) response class so that the error responses stay documented as JSON; the page is text/html
ReportLang = Annotated[Literal["en", "zh-CN"], Query(description="the report's language (the web app's)")]
ReportTz = Annotated[
    str | None,
    Query(
        max_length=64,
        pattern=r"^[A-Za-z0-9_+\-/]+$",
        description="IANA time zone of the times shown, e.g. Asia/Shanghai; "
        "default: the server's own zone (TZ, /etc/localtime)",
    ),
]


def server_zone() -> dt.tzinfo:
    """The server's own time zone as an IANA zone: `TZ`, else the zone /etc/localtime links to, else UTC."""
    names = [os.environ.get("TZ", "").lstrip(":")]
    try:
        link = os.path.realpath("/etc/localtime")
        if "/zoneinfo/" in link:
            names.append(link.split("/zoneinfo/", 1)[1])
    except OSError:
        pass
    for name in names:
        if name:
            try:
                return ZoneInfo(name)
            except (ZoneInfoNotFoundError, ValueError):
                continue
    return dt.UTC


def report_zone(tz: str | None) -> dt.tzinfo:
    """The zone `tz` names (422 naming `tz` if none does), or the server's."""
    if tz is None:
        return server_zone()
    try:
        return ZoneInfo(tz)
    except (ZoneInfoNotFoundError, ValueError, OSError):  # OSError: a folder of zones, e.g. "America"
        raise RequestValidationError(
            [
                {
                    "loc": ("query", "tz"),
                    "type": "value_error",
                    "msg": f"{tz!r} is not a time zone this server knows (an IANA name "
                    "such as Europe/Berlin or Asia/Shanghai)",
                }
            ]
        ) from None


def previous_session(db: Session, row: TrainingSession) -> TrainingSession | None:
    """The patient's session on the same device that ran before this one (ended, not cancelled)."""
    before = row.started_at or row.created_at
    return db.scalars(
        select(TrainingSession)
        .where(
            TrainingSession.patient_id == row.patient_id,
            TrainingSession.device == row.device,
            TrainingSession.id != row.id,
            TrainingSession.state.in_(SESSION_FINAL_STATES),
            TrainingSession.state != "cancelled",
            TrainingSession.started_at.is_not(None),
            TrainingSession.started_at < before,
        )
        .order_by(TrainingSession.started_at.desc(), TrainingSession.id.desc())
        .limit(1)
    ).first()


def assessment_history(
    db: Session, row: TrainingSession, request: Request | None = None
) -> tuple[Assessment | None, list[Assessment]]:
    """An assessment session's stored result (stored first from its result event once its process has gone)
    and the patient's results of the same protocol up to it, oldest first; (None, []) for a training session."""
    from backend.api.assessments import store_from_session

    if not (row.config or {}).get("assessment"):
        return None, []
    mgr = getattr(request.app.state, "session_manager", None) if request is not None else None
    if mgr is not None and mgr.is_live(row.id):
        have = None
    else:
        have = store_from_session(db, row)
        db.commit()
    if have is None:
        return None, []
    rows = db.scalars(
        select(Assessment)
        .where(
            Assessment.patient_id == row.patient_id,
            Assessment.protocol == have.protocol,
            Assessment.assessed_at <= have.assessed_at,
        )
        .order_by(Assessment.assessed_at, Assessment.id)
    ).all()
    return have, list(rows)


def plan_sessions_done_by(db: Session, plan_id: int, row: TrainingSession) -> int:
    """Sessions of the plan that ran and ended up to this one (this one included when it ran)."""
    stmt = (
        select(func.count())
        .select_from(TrainingSession)
        .where(
            TrainingSession.plan_id == plan_id,
            TrainingSession.started_at.is_not(None),
            TrainingSession.ended_at.is_not(None),
            TrainingSession.state != "cancelled",
        )
    )
    if row.started_at is not None:
        stmt = stmt.where(TrainingSession.started_at <= row.started_at)
    return int(db.scalar(stmt) or 0)


@router.get(
    "/sessions/{session_id}/report",
    response_model=None,
    responses={
        200: {
            "content": {"text/html": {"schema": {"type": "string"}}},
            "description": "the printable report page",
        }
    },
)
def session_report(
    session_id: SessionId,
    request: Request,
    db: SessionDep,
    user: CurrentUser,
    lang: ReportLang = "en",
    tz: ReportTz = None,
) -> HTMLResponse:
    """The printable session report as one HTML page: a summary a clinician signs (patient, plan, why it ended,
    the dose, key outcomes beside the previous session's, the events that matter, comment and signature lines),
    then an appendix (plots, all gains, settings, all metrics, balls, every event). `lang`: en or zh-CN;
    `tz`: the zone of the times shown (default: the server's)."""
    zone = report_zone(tz)
    row = get_session_for(db, user, session_id)
    metrics = ensure_metrics(db, row, request)
    patient = get_patient_for(db, user, row.patient_id)
    plan = db.get(TrainingPlan, row.plan_id) if row.plan_id else None
    plan_view = numbered_plans(db, row.patient_id, [plan])[0] if plan is not None else None
    events = event_dicts(db, row.id)
    uids = {ev["user_id"] for ev in events if ev["user_id"] is not None} | {row.therapist_id}
    uid = (row.end_detail or {}).get("user_id")
    if isinstance(uid, int):
        uids.add(uid)
    users = {u.id: (u.full_name or u.username) for u in db.scalars(select(User).where(User.id.in_(uids)))}
    prev = previous_session(db, row)
    previous = {"session": prev, "metrics": ensure_metrics(db, prev, request)} if prev is not None else None
    samples = load_plot_samples(db, row.id)
    dof = sum(1 for c in samples if c.startswith("q_") and c[2:].isdigit()) or None
    assessment, assessments = assessment_history(db, row, request)
    page = report.render_session_report(
        patient=patient,
        therapist=db.get(User, row.therapist_id),
        session=row,
        plan=plan_view,
        metrics=metrics,
        events=events,
        samples=samples,
        joint_names=(metrics or {}).get("joint_names") or joint_names(row.device, dof),
        actuator_kind=ACTUATOR_KIND.get(row.device),
        users=users,
        lang=lang,
        tz=zone,
        previous=previous,
        sessions_done=plan_sessions_done_by(db, plan.id, row) if plan is not None else None,
        assessment=assessment,
        assessments=assessments,
    )
    audit.record(db, user, "session.report", "session", row.id, patient_id=row.patient_id, lang=lang)
    db.commit()
    return HTMLResponse(page)


ProgressLimit = Annotated[int, Query(ge=1, le=500, description="sessions to return (the most recent)")]
ModeFilter = Annotated[
    Literal["passive", "active", "resistance"] | None,
    Query(description="only sessions that started in this mode"),
]
DeviceFilter = Annotated[
    Literal["pam3", "motor5", "motor3"] | None, Query(description="only sessions on this device")
]


def dose_brief(dose: dict[str, Any] | None) -> dict[str, Any] | None:
    """What the progress charts and the summary compare with the plan: running time (s, per mode), repetitions."""
    if not dose:
        return None
    return {
        k: dose.get(k)
        for k in (
            "running_s",
            "running_s_by_mode",
            "balls_touched",
            "balls_missed",
            "patient_work_j",
            "robot_work_j",
        )
    }


def numbered_plans(db: Session, patient_id: int, plans: Sequence[TrainingPlan]) -> list[dict[str, Any]]:
    """The plans as dicts of their columns with `number`: the plan's number for the patient (Plan 1, 2, ... as
    the web app and the plans API show it), which the report and the summary print instead of the id."""
    from backend.api.patients import plan_numbers

    numbers = plan_numbers(db, patient_id)
    return [
        {**{c.name: getattr(p, c.name) for c in TrainingPlan.__table__.columns}, "number": numbers.get(p.id)}
        for p in plans
    ]


def plan_brief(plan: TrainingPlan) -> dict[str, Any]:
    return {
        "id": plan.id,
        "device": plan.device,
        "mode": plan.mode,
        "controller": plan.controller,
        "minutes_per_session": plan.minutes_per_session,
        "target_repetitions": plan.target_repetitions,
        "sessions_per_week": plan.sessions_per_week,
        "sessions_prescribed": plan.sessions_prescribed,
        "archived": plan.archived,
        "created_at": plan.created_at,
    }


def scale_brief(row: Any) -> dict[str, Any]:
    return {
        "id": row.id,
        "scale": row.scale,
        "value": row.value,
        "joint": row.joint,
        "assessed_on": row.assessed_on,
        "note": row.note,
    }


@router.get("/patients/{patient_id}/progress")
def patient_progress(
    patient_id: PatientId,
    request: Request,
    db: SessionDep,
    user: CurrentUser,
    limit: ProgressLimit = 100,
    mode: ModeFilter = None,
    device: DeviceFilter = None,
) -> dict[str, Any]:
    """Outcome metrics across the patient's ended sessions, oldest first, with the metric definitions; each
    session's date, plan, end reason and dose (running time, repetitions); the patient's plans with their
    targets (minutes per session, repetitions, sessions a week); the clinical scale scores, oldest first.
    `mode` / `device` keep only the sessions in that mode / on that device (the plans and scales stay whole).
    Assessment sessions are not training: they are left out (their results: `GET /patients/{id}/assessments`)."""
    from backend.api.scales import scale_rows

    patient = get_patient_for(db, user, patient_id)
    stmt = select(TrainingSession).where(
        TrainingSession.patient_id == patient.id,
        TrainingSession.state.in_(SESSION_FINAL_STATES),
        TrainingSession.state != "cancelled",
    )
    if mode is not None:
        stmt = stmt.where(TrainingSession.mode == mode)
    if device is not None:
        stmt = stmt.where(TrainingSession.device == device)
    rows = _training_rows(
        db, stmt.order_by(TrainingSession.created_at.desc(), TrainingSession.id.desc()), limit
    )
    items = []
    for row in reversed(rows):
        metrics = ensure_metrics(db, row, request) or {}
        items.append(
            {
                "session_id": row.id,
                "device": row.device,
                "mode": row.mode,
                "state": row.state,
                "started_at": row.started_at,
                "ended_at": row.ended_at,
                "plan_id": row.plan_id,
                "end_reason": row.end_reason,
                "dose": dose_brief(row.dose),
                "metrics": {name: metrics.get(name) for name in METRICS if name in metrics},
                "joint_names": metrics.get("joint_names"),
            }
        )
    plans = db.scalars(
        select(TrainingPlan).where(TrainingPlan.patient_id == patient.id).order_by(TrainingPlan.id)
    ).all()
    scales = [scale_brief(r) for r in scale_rows(db, patient.id, newest_first=False)]
    audit.record(db, user, "patient.progress", "patient", patient.id, sessions=len(items))
    db.commit()
    return {
        "patient_id": patient.id,
        "items": items,
        "total": len(items),
        "definitions": _definitions(),
        "plans": [plan_brief(p) for p in plans],
        "scales": scales,
    }


def _training_rows(db: Session, stmt: Any, limit: int) -> list[TrainingSession]:
    """Up to `limit` rows of `stmt` (newest first) that are training sessions, not assessments (kind assessment:
    a config with an `assessment` table, which SQL cannot test alike on SQLite and PostgreSQL)."""
    out: list[TrainingSession] = []
    offset = 0
    while len(out) < limit:
        page = db.scalars(stmt.limit(limit).offset(offset)).all()
        out.extend(r for r in page if not is_assessment(r))
        if len(page) < limit:
            break
        offset += limit
    return out[:limit]


SummaryDate = Annotated[dt.date | None, Query(description="YYYY-MM-DD, a local date in `tz`")]
SUMMARY_EARLIEST, SUMMARY_LATEST = dt.date(1900, 1, 1), dt.date(9000, 12, 31)  # far from datetime's ends


def summary_range(
    date_from: dt.date | None, date_to: dt.date | None, zone: dt.tzinfo, first: dt.datetime | None
) -> tuple[dt.date, dt.date]:
    """The range's first and last local day: `to` defaults to today, `from` to the first session's day (else
    `to`). A range that ends before it starts, or longer than 10 years, is a 422 naming `from`."""
    today = dt.datetime.now(zone).date()
    for name, d in (("from", date_from), ("to", date_to)):
        if d is not None and not SUMMARY_EARLIEST <= d <= SUMMARY_LATEST:
            raise RequestValidationError(
                [
                    {
                        "loc": ("query", name),
                        "type": "value_error",
                        "msg": f"a date from {SUMMARY_EARLIEST.isoformat()} to {SUMMARY_LATEST.isoformat()}",
                    }
                ]
            )
    to = date_to or today
    start = date_from or (first.astimezone(zone).date() if first is not None else to)
    if start > to:
        raise RequestValidationError(
            [
                {
                    "loc": ("query", "from"),
                    "type": "value_error",
                    "msg": f"the range starts ({start.isoformat()}) after it ends ({to.isoformat()})",
                }
            ]
        )
    if (to - start).days > 3660:
        raise RequestValidationError(
            [{"loc": ("query", "from"), "type": "value_error", "msg": "a summary covers at most 10 years"}]
        )
    return start, to


SUMMARY_MAX_SESSIONS = 500


def _started_plus(started_at: dt.datetime | None, t_s: float | None) -> dt.datetime | None:
    """When an event happened: its session's start plus the event's session time (None without either)."""
    return started_at + dt.timedelta(seconds=t_s) if started_at is not None and t_s is not None else None


def summary_assessments(
    db: Session,
    patient_id: int,
    rows: Sequence[TrainingSession],
    t0: dt.datetime,
    t1: dt.datetime,
    device: str | None,
    request: Request | None = None,
) -> list[Assessment]:
    """The patient's stored assessment results from t0 to t1 (on `device`, when given), with the last of each
    protocol before t0 (the baseline); the range's ended assessment sessions are stored first."""
    from backend.api.assessments import store_from_session

    mgr = getattr(request.app.state, "session_manager", None) if request is not None else None
    for r in rows:
        if (r.config or {}).get("assessment") and not (mgr is not None and mgr.is_live(r.id)):
            store_from_session(db, r)
    db.commit()
    stmt = select(Assessment).where(Assessment.patient_id == patient_id, Assessment.assessed_at < t1)
    if device is not None:
        stmt = stmt.where(Assessment.device == device)
    out: list[Assessment] = []
    baseline: dict[str, Assessment] = {}
    for a in db.scalars(stmt.order_by(Assessment.assessed_at, Assessment.id)).all():
        if a.assessed_at < t0:
            baseline[a.protocol] = a
        else:
            out.append(a)
    return [*baseline.values(), *out]


@router.get(
    "/patients/{patient_id}/summary",
    response_model=None,
    responses={
        200: {
            "content": {"text/html": {"schema": {"type": "string"}}},
            "description": "the printable multi-session summary page",
        }
    },
)
def patient_summary(
    patient_id: PatientId,
    request: Request,
    db: SessionDep,
    user: CurrentUser,
    date_from: Annotated[SummaryDate, Query(alias="from")] = None,
    date_to: Annotated[SummaryDate, Query(alias="to")] = None,
    lang: ReportLang = "en",
    tz: ReportTz = None,
    mode: ModeFilter = None,
    device: DeviceFilter = None,
) -> HTMLResponse:
    """A printable summary of the sessions in a date range, for the physician or the insurer: the patient, the
    plans with their prescribed dose, each session with its dose (running time per mode, gains, repetitions)
    and why it ended, the key outcomes over time, the clinical scales, the robotic assessments' results per
    protocol (with the change from the first to the latest) and the safety events, with lines for a
    signature. `from` / `to`: local dates in `tz` (default: the first session's day and today); `lang`: en or
    zh-CN; `tz`: the zone of the dates and times shown (default: the server's); `mode` / `device`: only the
    sessions in that mode / on that device, as the progress tab filters them. The clinical scales in the range
    come with the last score of each before it (the baseline)."""
    from backend.api.scales import scale_rows
    from backend.exports import summary

    zone = report_zone(tz)
    patient = get_patient_for(db, user, patient_id)
    base = select(TrainingSession).where(
        TrainingSession.patient_id == patient.id,
        TrainingSession.state.in_(SESSION_FINAL_STATES),
        TrainingSession.state != "cancelled",
        TrainingSession.started_at.is_not(None),
    )
    if mode is not None:
        base = base.where(TrainingSession.mode == mode)
    if device is not None:
        base = base.where(TrainingSession.device == device)
    first = db.scalar(
        select(func.min(TrainingSession.started_at)).where(
            TrainingSession.patient_id == patient.id, TrainingSession.started_at.is_not(None)
        )
    )
    start, end = summary_range(date_from, date_to, zone, first)
    t0 = dt.datetime.combine(start, dt.time(), zone).astimezone(dt.UTC)
    t1 = dt.datetime.combine(end + dt.timedelta(days=1), dt.time(), zone).astimezone(dt.UTC)
    rows = db.scalars(
        base.where(TrainingSession.started_at >= t0, TrainingSession.started_at < t1)
        .order_by(TrainingSession.started_at, TrainingSession.id)
        .limit(SUMMARY_MAX_SESSIONS + 1)
    ).all()
    truncated = len(rows) > SUMMARY_MAX_SESSIONS
    rows = rows[:SUMMARY_MAX_SESSIONS]
    if mode is not None:  # an assessment runs in no training mode (its results are the assessments' section)
        rows = [r for r in rows if not is_assessment(r)]
    sessions = [{"session": r, "metrics": ensure_metrics(db, r, request)} for r in rows]
    ids = [r.id for r in rows]
    events: Sequence[SessionEvent] = []
    if ids:
        events = db.scalars(
            select(SessionEvent)
            .where(SessionEvent.session_id.in_(ids), SessionEvent.kind.in_(summary.SAFETY_KINDS))
            .order_by(SessionEvent.session_id, SessionEvent.seq)
        ).all()
    started = {r.id: r.started_at for r in rows}
    plan_ids = {r.plan_id for r in rows if r.plan_id is not None}
    plans = db.scalars(
        select(TrainingPlan)
        .where(
            TrainingPlan.patient_id == patient.id,
            or_(TrainingPlan.id.in_(plan_ids), TrainingPlan.archived.is_(False)),
        )
        .order_by(TrainingPlan.id)
    ).all()
    done = {
        p.id: int(
            db.scalar(
                select(func.count())
                .select_from(TrainingSession)
                .where(
                    TrainingSession.plan_id == p.id,
                    TrainingSession.started_at.is_not(None),
                    TrainingSession.ended_at.is_not(None),
                    TrainingSession.state != "cancelled",
                    TrainingSession.started_at < t1,
                )
            )
            or 0
        )
        for p in plans
    }
    all_scales = scale_rows(db, patient.id, newest_first=False)
    baseline: dict[tuple[str, str | None], Any] = {}
    for r in all_scales:  # the last score of each scale (and joint) before the range: the baseline
        if r.assessed_on < start:
            baseline[(r.scale, r.joint)] = r
    scales = sorted(
        [*baseline.values(), *(r for r in all_scales if start <= r.assessed_on <= end)],
        key=lambda r: (r.assessed_on, r.id),
    )
    assessments = summary_assessments(db, patient.id, rows, t0, t1, device, request)
    uids = (
        {r.therapist_id for r in rows}
        | {e.user_id for e in events if e.user_id is not None}
        | {s.recorded_by_id for s in scales if s.recorded_by_id is not None}
    )
    users = (
        {u.id: (u.full_name or u.username) for u in db.scalars(select(User).where(User.id.in_(uids)))}
        if uids
        else {}
    )
    page = summary.render_summary(
        patient=patient,
        plans=numbered_plans(db, patient.id, plans),
        sessions_done=done,
        sessions=sessions,
        events=[
            {
                "session_id": ev.session_id,
                "t_s": ev.t_s,
                "kind": ev.kind,
                "message": ev.message,
                "data": ev.data or {},
                "user_id": ev.user_id,
                "created_at": ev.created_at,
                "at": _started_plus(started.get(ev.session_id), ev.t_s),
            }
            for ev in events
        ],
        scales=scales,
        users=users,
        date_from=start,
        date_to=end,
        lang=lang,
        tz=zone,
        truncated=truncated,
        author=user.full_name or user.username,
        assessments=assessments,
        mode=mode,
        device=device,
    )
    audit.record(
        db,
        user,
        "patient.summary",
        "patient",
        patient.id,
        lang=lang,
        sessions=len(rows),
        date_from=start.isoformat(),
        date_to=end.isoformat(),
    )
    db.commit()
    return HTMLResponse(page)


def _definitions() -> dict[str, dict[str, Any]]:
    return {
        name: {
            "label": i.label,
            "unit": i.unit,
            "definition": i.definition,
            "source": i.source,
            "per_joint": i.per_joint,
        }
        for name, i in METRICS.items()
    }
