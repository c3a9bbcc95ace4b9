"""Outcome routes: what a therapist takes away from a session and what another system can read.

- `GET /api/v1/sessions/{id}/fhir`: the session as a FHIR R4 Bundle (`backend.fhir`), `application/fhir+json`.
- `GET /api/v1/sessions/{id}/report`: the printable report page (`backend.report`), HTML. It needs the bearer
  token like every route: the web app fetches it and opens the HTML (self-contained: inline SVG, inline CSS).
- `GET /api/v1/sessions/{id}/metrics`: the session's outcome metrics with the metric definitions.
- `GET /api/v1/patients/{id}/progress`: the metrics of the patient's ended sessions, oldest first.

Metrics are computed once, when a session ends (the session runtime calls `sim.metrics.compute_session_metrics`
and stores the result in `session.metrics`); a session that ended without them (an interrupted one, or one
from before metrics existed) gets them computed here from its stored samples and events, and stored.
Scoping is the patients API's: a session of another therapist's patient answers 404. Every export writes an
audit entry.

Imports the backbone (`backend.deps`, `backend.models`, `backend.api.patients.get_patient_for`) and the
outcome modules; never the session runtime (the chunk format is the model's, decoded here).
"""
from __future__ import annotations

import zlib
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, HTTPException, Path, Query, status
from fastapi.responses import HTMLResponse, JSONResponse
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend import audit, fhir, report
from backend.api.common import ERROR_RESPONSES, PatientId
from backend.api.patients import get_patient_for
from backend.deps import CurrentUser, SessionDep
from backend.models import (
    SESSION_FINAL_STATES,
    SessionEvent,
    SessionSampleChunk,
    TrainingPlan,
    TrainingSession,
    User,
)
from backend.schemas.common import MAX_ID
from sim.metrics import METRICS, compute_session_metrics

router = APIRouter(tags=["outcomes"], responses=ERROR_RESPONSES)

SessionId = Annotated[int, Path(ge=1, le=MAX_ID, description="session id")]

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


def load_samples(db: Session, session_id: int) -> dict[str, np.ndarray]:
    """All samples of a session as {column: (N,) float64}, chunks concatenated in `seq` order.

    A chunk whose columns differ from the first chunk's is aligned by name (missing columns NaN)."""
    chunks = db.scalars(select(SessionSampleChunk).where(SessionSampleChunk.session_id == session_id)
                        .order_by(SessionSampleChunk.seq)).all()
    if not chunks:
        return {}
    columns = list(chunks[0].columns)
    blocks = []
    for c in chunks:
        raw = zlib.decompress(c.payload) if c.compression == "zlib" else bytes(c.payload)
        arr = np.frombuffer(raw, dtype="<f8").reshape(c.n_samples, len(c.columns))
        if list(c.columns) != columns:
            aligned = np.full((c.n_samples, len(columns)), np.nan)
            for j, name in enumerate(c.columns):
                if name in columns:
                    aligned[:, columns.index(name)] = arr[:, j]
            arr = aligned
        blocks.append(arr)
    data = np.concatenate(blocks, axis=0)
    return {name: data[:, j].copy() for j, name in enumerate(columns)}


def event_dicts(db: Session, session_id: int) -> list[dict[str, Any]]:
    rows = db.scalars(select(SessionEvent).where(SessionEvent.session_id == session_id)
                      .order_by(SessionEvent.seq)).all()
    return [{"seq": r.seq, "t_s": r.t_s, "kind": r.kind, "message": r.message, "data": r.data or {},
             "user_id": r.user_id, "created_at": r.created_at} for r in rows]


def joint_names(device: str | None, dof: int | None = None) -> list[str]:
    names = list(JOINT_LABELS.get(device or "", []))
    if dof is not None and len(names) != dof:
        names = [f"joint {i}" for i in range(dof)]
    return names


def compute_for(db: Session, row: TrainingSession) -> dict[str, Any]:
    """Outcome metrics of a session from what is stored (samples and events)."""
    samples = load_samples(db, row.id)
    config = row.config or {}
    facts = config.get("facts") or {}          # what the session API learnt when it built the session
    dt = float(config.get("dt_s") or CONTROL_PERIOD_S)
    dof = sum(1 for c in samples if c.startswith("q_") and c[2:].isdigit())
    names = facts.get("joint_names") or JOINT_LABELS.get(row.device)
    if names is not None and dof and len(names) != dof:
        names = None
    return compute_session_metrics(samples, event_dicts(db, row.id), dt, joint_names=names,
                                   actuator_kind=facts.get("actuator_kind") or ACTUATOR_KIND.get(row.device))


def ensure_metrics(db: Session, row: TrainingSession) -> dict[str, Any] | None:
    """The stored metrics; computed and stored first for an ended session that has none."""
    if row.metrics is None and row.state in SESSION_FINAL_STATES:
        row.metrics = compute_for(db, row)
        db.commit()
    return row.metrics


@router.get("/sessions/{session_id}/fhir", response_model=None,
            responses={200: {"content": {"application/fhir+json": {"schema": {"type": "object"}}},
                             "description": "a FHIR R4 Bundle (type collection)"}})
def session_fhir(session_id: SessionId, db: SessionDep, user: CurrentUser) -> JSONResponse:
    """The session as a FHIR R4 Bundle: Patient, Practitioner, Device, Procedure, metric Observations."""
    row = get_session_for(db, user, session_id)
    metrics = ensure_metrics(db, row)
    patient = get_patient_for(db, user, row.patient_id)
    therapist = db.get(User, row.therapist_id)
    bundle = fhir.session_bundle(patient, therapist, row, metrics)
    audit.record(db, user, "session.export_fhir", "session", row.id, patient_id=row.patient_id)
    db.commit()
    return JSONResponse(bundle, media_type="application/fhir+json")


@router.get("/sessions/{session_id}/metrics")
def session_metrics(session_id: SessionId, db: SessionDep, user: CurrentUser) -> dict[str, Any]:
    """The session's outcome metrics (None until it ends) and what each one means."""
    row = get_session_for(db, user, session_id)
    metrics = ensure_metrics(db, row)
    return {"session_id": row.id, "state": row.state, "metrics": metrics, "definitions": _definitions()}


# default (JSON) response class so that the error responses stay documented as JSON; the page is text/html
@router.get("/sessions/{session_id}/report", response_model=None,
            responses={200: {"content": {"text/html": {"schema": {"type": "string"}}},
                             "description": "the printable report page"}})
def session_report(session_id: SessionId, db: SessionDep, user: CurrentUser) -> HTMLResponse:
    """The printable session report (patient, plan, settings, metrics, plots, events) as one HTML page."""
    row = get_session_for(db, user, session_id)
    metrics = ensure_metrics(db, row)
    patient = get_patient_for(db, user, row.patient_id)
    plan = db.get(TrainingPlan, row.plan_id) if row.plan_id else None
    events = event_dicts(db, row.id)
    uids = {ev["user_id"] for ev in events if ev["user_id"] is not None} | {row.therapist_id}
    users = {u.id: (u.full_name or u.username) for u in db.scalars(select(User).where(User.id.in_(uids)))}
    samples = load_samples(db, row.id)
    dof = sum(1 for c in samples if c.startswith("q_") and c[2:].isdigit()) or None
    page = report.render_session_report(
        patient=patient, therapist=db.get(User, row.therapist_id), session=row, plan=plan, metrics=metrics,
        events=events, samples=samples, joint_names=(metrics or {}).get("joint_names")
        or joint_names(row.device, dof), actuator_kind=ACTUATOR_KIND.get(row.device), users=users)
    audit.record(db, user, "session.report", "session", row.id, patient_id=row.patient_id)
    db.commit()
    return HTMLResponse(page)


ProgressLimit = Annotated[int, Query(ge=1, le=500, description="sessions to return (the most recent)")]


@router.get("/patients/{patient_id}/progress")
def patient_progress(patient_id: PatientId, db: SessionDep, user: CurrentUser,
                     limit: ProgressLimit = 100) -> dict[str, Any]:
    """Outcome metrics across the patient's ended sessions, oldest first, with the metric definitions."""
    patient = get_patient_for(db, user, patient_id)
    rows = db.scalars(select(TrainingSession).where(TrainingSession.patient_id == patient.id,
                                                    TrainingSession.state.in_(SESSION_FINAL_STATES))
                      .order_by(TrainingSession.created_at.desc(), TrainingSession.id.desc()).limit(limit)).all()
    items = []
    for row in reversed(rows):
        metrics = ensure_metrics(db, row) or {}
        items.append({
            "session_id": row.id, "device": row.device, "mode": row.mode, "state": row.state,
            "started_at": row.started_at, "ended_at": row.ended_at,
            "metrics": {name: metrics.get(name) for name in METRICS if name in metrics},
            "joint_names": metrics.get("joint_names"),
        })
    audit.record(db, user, "patient.progress", "patient", patient.id, sessions=len(items))
    db.commit()
    return {"patient_id": patient.id, "items": items, "total": len(items), "definitions": _definitions()}


def _definitions() -> dict[str, dict[str, Any]]:
    return {name: {"label": i.label, "unit": i.unit, "definition": i.definition, "source": i.source,
                   "per_joint": i.per_joint} for name, i in METRICS.items()}
