"""`/api/v1/patients`: patient records and their training plans.

A therapist sees and changes only their own patients (another therapist's patient answers 404, as if it did
not exist); an admin sees all of them and may hand a patient to another therapist (`owner_id`). Records are
archived, never deleted (`DELETE` archives). Every read and write writes an audit entry in the same
transaction as the change.
"""
from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, status
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError
from sqlalchemy import Select, func, or_, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend import audit
from backend.api.common import ERROR_RESPONSES, PatientId, PlanId, field_error
from backend.deps import CurrentUser, SessionDep
from backend.models import Patient, TrainingPlan, User
from backend.schemas import (
    PatientCreate,
    PatientPublic,
    PatientsPublic,
    PatientUpdate,
    TrainingPlanCreate,
    TrainingPlanPublic,
    TrainingPlansPublic,
    TrainingPlanUpdate,
)

router = APIRouter(prefix="/patients", tags=["patients"], responses=ERROR_RESPONSES)

Limit = Annotated[int, Query(ge=1, le=200, description="page size")]
Offset = Annotated[int, Query(ge=0, le=1_000_000, description="rows to skip")]
IncludeArchived = Annotated[bool, Query(description="include archived records")]
Search = Annotated[str | None, Query(max_length=200, pattern=r"^[^\x00]*$",
                                     description="part of the name or record number (case-insensitive)")]


def _visible(stmt: Select, user: User) -> Select:
    return stmt if user.is_admin else stmt.where(Patient.owner_id == user.id)


def get_patient_for(db: Session, user: User, patient_id: int) -> Patient:
    """The patient `patient_id` if `user` may see it, else 404. Other parts (sessions, reports) use this
    to scope their routes the same way."""
    patient = db.get(Patient, patient_id)
    if patient is None or (not user.is_admin and patient.owner_id != user.id):
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"patient {patient_id} not found")
    return patient


def _record_number_taken(record_number: str) -> HTTPException:
    return HTTPException(status.HTTP_409_CONFLICT,
                         detail=f"record number {record_number!r} belongs to another patient record")


def _commit_or_conflict(db: Session, record_number: str | None) -> None:
    try:
        db.commit()
    except IntegrityError:
        db.rollback()
        raise _record_number_taken(record_number or "") from None


@router.get("", response_model=PatientsPublic)
def list_patients(db: SessionDep, user: CurrentUser, q: Search = None, limit: Limit = 50, offset: Offset = 0,
                  include_archived: IncludeArchived = False) -> PatientsPublic:
    """Your patients, by name, with an optional search over name and record number."""
    stmt = _visible(select(Patient), user)
    if not include_archived:
        stmt = stmt.where(Patient.archived.is_(False))
    if q:
        pattern = "%" + q.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_") + "%"
        stmt = stmt.where(or_(Patient.name.ilike(pattern, escape="\\"),
                              Patient.record_number.ilike(pattern, escape="\\")))
    # One round trip for the page and the total (a window count); a second only for a page past the end.
    result = db.execute(stmt.add_columns(func.count().over().label("total"))
                        .order_by(Patient.name, Patient.id).limit(limit).offset(offset)).all()
    rows = [r[0] for r in result]
    total = result[0][1] if result else (db.scalar(select(func.count()).select_from(stmt.subquery())) or 0)
    audit.record(db, user, "patient.list", "patient", None, q=q, include_archived=include_archived,
                 offset=offset, ids=[p.id for p in rows])
    page = PatientsPublic(items=[PatientPublic.model_validate(p) for p in rows], total=total)
    db.commit()
    return page


@router.post("", response_model=PatientPublic, status_code=status.HTTP_201_CREATED)
def create_patient(body: PatientCreate, db: SessionDep, user: CurrentUser) -> Patient:
    """Create a patient record owned by you."""
    # The unique constraint is the check (no look-up first): a taken record number fails the flush -> 409.
    patient = Patient(**body.model_dump(), owner_id=user.id)
    db.add(patient)
    try:
        db.flush()
    except IntegrityError:
        db.rollback()
        raise _record_number_taken(body.record_number) from None
    audit.record(db, user, "patient.create", "patient", patient.id, fields=sorted(body.model_fields_set))
    _commit_or_conflict(db, body.record_number)
    return patient


@router.get("/{patient_id}", response_model=PatientPublic)
def read_patient(patient_id: PatientId, db: SessionDep, user: CurrentUser) -> Patient:
    """One patient record (archived ones too)."""
    patient = get_patient_for(db, user, patient_id)
    audit.record(db, user, "patient.read", "patient", patient.id)
    db.commit()
    return patient


@router.patch("/{patient_id}", response_model=PatientPublic)
def update_patient(patient_id: PatientId, body: PatientUpdate, db: SessionDep, user: CurrentUser) -> Patient:
    """Change the fields sent; `null` clears an optional field, `archived: false` restores a record."""
    patient = get_patient_for(db, user, patient_id)
    changes = body.model_dump(exclude_unset=True)
    if changes.get("owner_id", patient.owner_id) != patient.owner_id:
        if not user.is_admin:
            raise HTTPException(status.HTTP_403_FORBIDDEN, detail="only an admin can hand a patient to "
                                                                  "another therapist")
        owner = db.get(User, changes["owner_id"])
        if owner is None or not owner.is_active:
            raise field_error(("body", "owner_id"), f"no active user with id {changes['owner_id']}")
    new_number = changes.get("record_number")
    if (new_number is not None and new_number != patient.record_number
            and db.scalar(select(Patient.id).where(Patient.record_number == new_number)) is not None):
        raise _record_number_taken(new_number)
    for key, value in changes.items():
        setattr(patient, key, value)
    audit.record(db, user, "patient.update", "patient", patient.id, fields=sorted(changes))
    _commit_or_conflict(db, new_number)
    return patient


@router.delete("/{patient_id}", response_model=PatientPublic)
def archive_patient(patient_id: PatientId, db: SessionDep, user: CurrentUser) -> Patient:
    """Archive a patient record (records are kept; `PATCH {"archived": false}` restores it)."""
    patient = get_patient_for(db, user, patient_id)
    patient.archived = True
    audit.record(db, user, "patient.archive", "patient", patient.id)
    db.commit()
    return patient


# --- training plans ---------------------------------------------------------------------------------------

def _get_plan(db: Session, patient: Patient, plan_id: int) -> TrainingPlan:
    plan = db.get(TrainingPlan, plan_id)
    if plan is None or plan.patient_id != patient.id:
        raise HTTPException(status.HTTP_404_NOT_FOUND,
                            detail=f"training plan {plan_id} of patient {patient.id} not found")
    return plan


@router.get("/{patient_id}/plans", response_model=TrainingPlansPublic)
def list_plans(patient_id: PatientId, db: SessionDep, user: CurrentUser,
               include_archived: IncludeArchived = False) -> TrainingPlansPublic:
    """The patient's training plans, newest first."""
    patient = get_patient_for(db, user, patient_id)
    stmt = select(TrainingPlan).where(TrainingPlan.patient_id == patient.id)
    if not include_archived:
        stmt = stmt.where(TrainingPlan.archived.is_(False))
    rows = db.scalars(stmt.order_by(TrainingPlan.id.desc())).all()
    audit.record(db, user, "training_plan.list", "patient", patient.id, ids=[p.id for p in rows])
    page = TrainingPlansPublic(items=[TrainingPlanPublic.model_validate(p) for p in rows], total=len(rows))
    db.commit()
    return page


@router.post("/{patient_id}/plans", response_model=TrainingPlanPublic, status_code=status.HTTP_201_CREATED)
def create_plan(patient_id: PatientId, body: TrainingPlanCreate, db: SessionDep,
                user: CurrentUser) -> TrainingPlan:
    """Prescribe a training plan for the patient."""
    patient = get_patient_for(db, user, patient_id)
    if patient.archived:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=f"patient {patient.id} is archived")
    plan = TrainingPlan(patient_id=patient.id, created_by_id=user.id, **body.model_dump())
    db.add(plan)
    db.flush()
    audit.record(db, user, "training_plan.create", "training_plan", plan.id, patient_id=patient.id)
    db.commit()
    return plan


@router.get("/{patient_id}/plans/{plan_id}", response_model=TrainingPlanPublic)
def read_plan(patient_id: PatientId, plan_id: PlanId, db: SessionDep, user: CurrentUser) -> TrainingPlan:
    """One training plan."""
    patient = get_patient_for(db, user, patient_id)
    plan = _get_plan(db, patient, plan_id)
    audit.record(db, user, "training_plan.read", "training_plan", plan.id, patient_id=patient.id)
    db.commit()
    return plan


@router.patch("/{patient_id}/plans/{plan_id}", response_model=TrainingPlanPublic)
def update_plan(patient_id: PatientId, plan_id: PlanId, body: TrainingPlanUpdate, db: SessionDep,
                user: CurrentUser) -> TrainingPlan:
    """Change the fields sent; the result must still be a valid plan."""
    patient = get_patient_for(db, user, patient_id)
    plan = _get_plan(db, patient, plan_id)
    changes = body.model_dump(exclude_unset=True)
    archived = changes.pop("archived", None)
    merged: dict[str, Any] = {
        k: getattr(plan, k) for k in ("device", "mode", "controller", "params", "trajectory",
                                      "sessions_prescribed", "notes")
    }
    merged.update(changes)
    try:
        TrainingPlanCreate.model_validate(merged)
    except ValidationError as exc:
        errors = [{"loc": ("body", *e["loc"]), "msg": e["msg"], "type": e["type"]} for e in exc.errors()]
        raise RequestValidationError(errors) from None
    for key, value in changes.items():
        setattr(plan, key, value)
    if archived is not None:
        plan.archived = archived
        changes["archived"] = archived
    audit.record(db, user, "training_plan.update", "training_plan", plan.id, patient_id=patient.id,
                 fields=sorted(changes))
    db.commit()
    return plan
