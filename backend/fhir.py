"""FHIR R4 export of a training session: what another clinical system can read.

`session_bundle(patient, therapist, session, metrics) -> dict` builds a Bundle (type `collection`) of
- Patient (record number as identifier, name, sex, birth date),
- Practitioner (the therapist),
- Device (the exoskeleton: pam3 / motor5 / motor3, simulated or hardware),
- Procedure (the session: status from its state, performed period, mode and controller in the note),
- one Observation per outcome metric (`sim.metrics.METRICS`; UCUM units; per-joint metrics as components;
  a metric that could not be computed carries `dataAbsentReason` and the reason as a note),
- a panel Observation that groups them with `hasMember`.
Every resource has a `urn:uuid:` fullUrl derived from the session id, so a second export of the same session
produces the same identifiers. The shape is R4 (4.0.1); it validates with `fhir.resources.R4B` (4.3.0, the
R4 subpackage the installed fhir.resources 8 ships; the top-level package is R5), whose Patient, Practitioner,
Device, Procedure, Observation and Bundle are those of R4.

Inputs are ORM rows (`backend.models`) or plain dicts with the same field names. Imports `sim.metrics` and
nothing from the web layer; validation (`validate_bundle`) imports `fhir.resources` lazily.
"""
from __future__ import annotations

import datetime as dt
import math
import uuid
from collections.abc import Mapping
from typing import Any

from sim.metrics import METRICS

UCUM = "http://unitsofmeasure.org"
METRIC_SYSTEM = "urn:exorehab:fhir:metric"            # local code system of ExoRehab's outcome metrics
RECORD_NUMBER_SYSTEM = "urn:exorehab:patient-record-number"
USER_SYSTEM = "urn:exorehab:user"
SESSION_SYSTEM = "urn:exorehab:session"
OBS_CATEGORY = "http://terminology.hl7.org/CodeSystem/observation-category"
DATA_ABSENT = "http://terminology.hl7.org/CodeSystem/data-absent-reason"
_NAMESPACE = uuid.UUID("6f1b7c1e-3d2a-4c5e-9a8b-0e7d2f4c1a90")   # uuid5 namespace for stable fullUrls

DEVICE_NAMES = {
    "pam3": "ExoRehab PAM 3-DOF upper-limb exoskeleton (pneumatic artificial muscles)",
    "motor5": "ExoRehab motor-driven 5-DOF upper-limb exoskeleton",
    "motor3": "ExoRehab motor-driven 5-DOF upper-limb exoskeleton, wrist locked (3 DOF)",
}
# session state -> Procedure.status (R4 event-status)
PROCEDURE_STATUS = {
    "created": "preparation", "running": "in-progress", "paused": "on-hold", "stopped": "completed",
    "estopped": "stopped", "faulted": "stopped", "interrupted": "stopped",
}
SEX_TO_GENDER = {"female": "female", "male": "male", "other": "other", "unknown": "unknown"}


def _get(obj: Any, name: str, default: Any = None) -> Any:
    if obj is None:
        return default
    if isinstance(obj, Mapping):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _instant(value: Any) -> str | None:
    """An ISO 8601 date-time with a time zone (FHIR requires one); naive values are taken as UTC."""
    if value is None:
        return None
    if isinstance(value, str):
        value = dt.datetime.fromisoformat(value)
    if value.tzinfo is None:
        value = value.replace(tzinfo=dt.UTC)
    return value.astimezone(dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")


def _date(value: Any) -> str | None:
    if value is None:
        return None
    if isinstance(value, str):
        return dt.date.fromisoformat(value[:10]).isoformat()
    if isinstance(value, dt.datetime):
        return value.date().isoformat()
    return value.isoformat()


def _urn(*parts: Any) -> str:
    return "urn:uuid:" + str(uuid.uuid5(_NAMESPACE, "/".join(str(p) for p in parts)))


def _quantity(value: float, unit: str) -> dict:
    return {"value": value, "unit": unit, "system": UCUM, "code": unit}


def _number(value: Any) -> float | int | None:
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return round(value, 9) if math.isfinite(value) else None
    return None


def _absent(reason: str | None) -> dict:
    return {"coding": [{"system": DATA_ABSENT, "code": "not-applicable", "display": "Not Applicable"}],
            "text": reason or "not computed"}


def _metric_observation(name: str, value: Any, joint_names: list[str], reason: str | None, base: dict) -> dict:
    info = METRICS[name]
    obs = dict(base)
    obs["code"] = {"coding": [{"system": METRIC_SYSTEM, "code": name, "display": info.label}],
                   "text": info.label}
    obs["note"] = [{"text": info.definition + (f" Source: {info.source}." if info.source != "-" else "")}]
    if info.per_joint:
        values = value if isinstance(value, list) else None
        if values is None:
            obs["dataAbsentReason"] = _absent(reason)
            return obs
        comps = []
        for i, v in enumerate(values):
            joint = joint_names[i] if i < len(joint_names) else f"joint_{i}"
            comp: dict[str, Any] = {"code": {"coding": [{"system": METRIC_SYSTEM, "code": f"{name}.{joint}",
                                                         "display": f"{info.label}, {joint}"}],
                                             "text": f"{info.label}, {joint}"}}
            num = _number(v)
            if num is None:
                comp["dataAbsentReason"] = _absent(reason)
            else:
                comp["valueQuantity"] = _quantity(num, info.unit)
            comps.append(comp)
        obs["component"] = comps
        return obs
    num = _number(value)
    if num is None:
        obs["dataAbsentReason"] = _absent(reason)
        obs["note"].append({"text": f"Not computed: {reason}" if reason else "Not computed."})
    else:
        obs["valueQuantity"] = _quantity(num, info.unit)
    return obs


def session_bundle(patient: Any, therapist: Any, session: Any, metrics: Mapping[str, Any] | None) -> dict:
    """The FHIR R4 Bundle (a JSON-ready dict) of one session with its outcome metrics.

    patient / therapist / session: `backend.models` rows (Patient, User, TrainingSession) or dicts with the
    same field names; metrics: `sim.metrics.compute_session_metrics` output (None before the session ended:
    then only the Patient, Practitioner, Device and Procedure are exported).
    """
    sid = _get(session, "id")
    pid = _get(patient, "id")
    uid = _get(therapist, "id")
    device_code = _get(session, "device") or "unknown"
    urls = {
        "patient": _urn("patient", pid), "practitioner": _urn("user", uid),
        "device": _urn("device", device_code, _get(_get(session, "config", {}), "plant", "sim")),
        "procedure": _urn("session", sid), "panel": _urn("session", sid, "panel"),
    }
    entries: list[dict] = []

    pat: dict[str, Any] = {"resourceType": "Patient", "id": str(pid),
                           "identifier": [{"system": RECORD_NUMBER_SYSTEM,
                                           "value": str(_get(patient, "record_number"))}],
                           "name": [{"text": str(_get(patient, "name"))}]}
    gender = SEX_TO_GENDER.get(_get(patient, "sex") or "")
    if gender:
        pat["gender"] = gender
    if _get(patient, "birth_date"):
        pat["birthDate"] = _date(_get(patient, "birth_date"))
    entries.append({"fullUrl": urls["patient"], "resource": pat})

    prac = {"resourceType": "Practitioner", "id": str(uid),
            "identifier": [{"system": USER_SYSTEM, "value": str(_get(therapist, "username"))}],
            "name": [{"text": str(_get(therapist, "full_name") or _get(therapist, "username"))}]}
    entries.append({"fullUrl": urls["practitioner"], "resource": prac})

    plant_kind = _get(_get(session, "config", {}) or {}, "plant", None) or "sim"
    device = {"resourceType": "Device", "id": f"{device_code}-{plant_kind}",
              "status": "active",
              "deviceName": [{"name": DEVICE_NAMES.get(device_code, device_code), "type": "user-friendly-name"},
                             {"name": device_code, "type": "model-name"}],
              "type": {"text": "Upper-limb rehabilitation exoskeleton"
                       + (" (MuJoCo simulation)" if plant_kind == "sim" else " (hardware)")}}
    entries.append({"fullUrl": urls["device"], "resource": device})

    state = _get(session, "state") or "created"
    started, ended = _instant(_get(session, "started_at")), _instant(_get(session, "ended_at"))
    proc: dict[str, Any] = {
        "resourceType": "Procedure", "id": str(sid),
        "identifier": [{"system": SESSION_SYSTEM, "value": str(sid)}],
        "status": PROCEDURE_STATUS.get(state, "unknown"),
        "code": {"text": "Robot-assisted upper-limb rehabilitation training session"},
        "subject": {"reference": urls["patient"]},
        "performer": [{"actor": {"reference": urls["practitioner"]}}],
        "usedReference": [{"reference": urls["device"]}],
        "note": [{"text": f"Device {device_code}, mode {_get(session, 'mode')}, controller "
                          f"{_get(session, 'controller') or 'default'}, final state {state}."
                          + (f" Reason: {_get(session, 'fault_reason')}" if _get(session, "fault_reason")
                             else "")}],
    }
    if state in ("estopped", "faulted", "interrupted"):
        proc["statusReason"] = {"text": str(_get(session, "fault_reason") or state)}
    if started:
        proc["performedPeriod"] = {"start": started, **({"end": ended} if ended else {})}
    entries.append({"fullUrl": urls["procedure"], "resource": proc})

    if metrics:
        effective = ({"effectivePeriod": {"start": started, **({"end": ended} if ended else {})}}
                     if started else {})
        base = {"resourceType": "Observation",
                "status": "final" if state in PROCEDURE_STATUS and PROCEDURE_STATUS[state] in
                ("completed", "stopped") else "preliminary",
                "category": [{"coding": [{"system": OBS_CATEGORY, "code": "therapy", "display": "Therapy"}]}],
                "subject": {"reference": urls["patient"]},
                "performer": [{"reference": urls["practitioner"]}],
                "device": {"reference": urls["device"]},
                "partOf": [{"reference": urls["procedure"]}],
                **effective}
        joint_names = [str(j) for j in (metrics.get("joint_names") or [])]
        unavailable = metrics.get("unavailable") or {}
        members = []
        for name in METRICS:
            if name not in metrics:
                continue
            obs = _metric_observation(name, metrics[name], joint_names, unavailable.get(name), base)
            obs["id"] = f"{sid}-{name.replace('_', '-')}"
            url = _urn("session", sid, "metric", name)
            entries.append({"fullUrl": url, "resource": obs})
            members.append({"reference": url, "display": METRICS[name].label})
        panel = dict(base)
        panel.update({"id": f"{sid}-panel",
                      "code": {"coding": [{"system": METRIC_SYSTEM, "code": "session-outcome-panel",
                                           "display": "Rehabilitation session outcome panel"}],
                               "text": "Rehabilitation session outcome panel"},
                      "hasMember": members})
        entries.insert(4, {"fullUrl": urls["panel"], "resource": panel})

    return {"resourceType": "Bundle", "id": f"exorehab-session-{sid}", "type": "collection",
            "timestamp": _instant(_get(session, "ended_at") or _get(session, "created_at")
                                  or dt.datetime.now(dt.UTC)),
            "entry": entries}


def validate_bundle(bundle: Mapping[str, Any]) -> Any:
    """Parse the bundle with fhir.resources (R4B models); raises pydantic's ValidationError when invalid."""
    from fhir.resources.R4B.bundle import Bundle

    return Bundle.model_validate(dict(bundle))
