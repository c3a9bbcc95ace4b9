"""FHIR R4 export of a training session: what another clinical system can read.

`session_bundle(patient, therapist, session, metrics) -> dict` builds a Bundle (type `collection`) of
- Patient (record number as identifier, name, sex, birth date),
- Practitioner (the therapist),
- Device (the exoskeleton: pam3 / motor5 / motor3, simulated or hardware),
- Procedure (the session: status from its state, performed period, mode and controller in the note),
- one Observation per outcome metric (`outcomes.metrics.METRICS`; UCUM units; per-joint metrics as components;
  a metric that could not be computed carries `dataAbsentReason` and the reason as a note),
- a panel Observation that groups them with `hasMember`,
- the dose on record (`session.dose`, `backend.runtime.dose`), once the session ended: an Observation "Exercise duration"
  (LOINC 55411-3, the one standard code that fits; in min, with the running time per mode as components coded in
  `urn:exorehab:fhir:dose`) and an Observation `session-dose` (project code system `urn:exorehab:fhir:dose`: no
  standard code exists for a rehabilitation robot's gains) whose components are each gain's time-weighted
  mean, min and max (`gain.K1.mean`, vectors per axis or joint: `gain.F_g.z.max`), `balls-touched`,
  `balls-missed`, `patient-work`, `robot-work` and `changes`, with UCUM units; both are members of the panel.

Why the session ended (`session.end_reason`, `end_detail`) is the Procedure's `outcome` (coded in
`urn:exorehab:fhir:end-reason` with the reasons of `sim.session.states.END_REASONS`, and the sentence the report
prints as text), its `statusReason` when it did not run to its normal end, and a note. `status` follows the end
reason: completed and stopped (a therapist's stop) -> completed; safety_stop, estop, fault, interrupted ->
stopped; cancelled -> not-done (sessions without an end reason: from their state, as before).
Every resource has a `urn:uuid:` fullUrl derived from the session id, so a second export of the same session
produces the same identifiers. The shape is R4 (4.0.1); it validates with `fhir.resources.R4B` (4.3.0, the
R4 subpackage the installed fhir.resources 8 ships; the top-level package is R5), whose Patient, Practitioner,
Device, Procedure, Observation and Bundle are those of R4.

`patient_scales_bundle(patient, scales, users) -> dict` exports the clinical scales a therapist recorded
(`backend.core.scales`) as Observations (category `survey`): FMA-UE and ARAT as `valueInteger`, a Modified Ashworth
grade as a code of `urn:exorehab:fhir:mas-grade` (so that 1+ stays 1+) with the joint as `bodySite`. Their codes
are in the local code system `urn:exorehab:fhir:clinical-scale` (fma-ue, arat, mas); `SCALE_STANDARD_CODES` holds
the standard (LOINC) codings to list first, empty until a code is confirmed (docs/fhir.md).

The same bundle carries the patient's robotic assessment results (`sim.assess`: rom, workspace, reaching,
stored as `assessment` rows): per result the Device, the assessment session as a Procedure (the fullUrl and id
`session_bundle` gives the session) and one panel Observation (category exam, `effectiveDateTime` the session's
start, `partOf` the Procedure) whose components are the key figures in UCUM units, coded in the project's
`urn:exorehab:fhir:assessment` (`rom.<joint>`, `workspace.area`, `reaching.reaction-time`, ...: no standard code is
confirmed for them), without a referenceRange (no healthy-adult range is cited: docs/assessments.md).

Inputs are ORM rows (`backend.core.models`) or plain dicts with the same field names. Imports `outcomes.metrics` and
nothing from the web layer; validation (`validate_bundle`) imports `fhir.resources` lazily.
"""

from __future__ import annotations

import datetime as dt
import math
import uuid
from collections.abc import Mapping
from typing import Any

from outcomes.metrics import METRICS

UCUM = "http://unitsofmeasure.org"
LOINC = "http://loinc.org"
DOSE_SYSTEM = "urn:exorehab:fhir:dose"  # local code system of the dose on record
END_REASON_SYSTEM = "urn:exorehab:fhir:end-reason"  # local code system of sim.session.states.END_REASONS
METRIC_SYSTEM = "urn:exorehab:fhir:metric"  # local code system of ExoRehab's outcome metrics
RECORD_NUMBER_SYSTEM = "urn:exorehab:patient-record-number"
USER_SYSTEM = "urn:exorehab:user"
SESSION_SYSTEM = "urn:exorehab:session"
ASSESSMENT_SYSTEM = "urn:exorehab:fhir:assessment"  # local code system of the robotic assessments' figures
ASSESSMENT_ID_SYSTEM = "urn:exorehab:assessment"
#: The training outcome metrics an assessment session's bundle keeps (see `session_bundle`).
ASSESSMENT_SESSION_METRICS = ("duration_s",)
OBS_CATEGORY = "http://terminology.hl7.org/CodeSystem/observation-category"
DATA_ABSENT = "http://terminology.hl7.org/CodeSystem/data-absent-reason"
_NAMESPACE = uuid.UUID("6f1b7c1e-3d2a-4c5e-9a8b-0e7d2f4c1a90")  # uuid5 namespace for stable fullUrls

DEVICE_NAMES = {
    "pam3": "ExoRehab PAM 3-DOF upper-limb exoskeleton (pneumatic artificial muscles)",
    "motor5": "ExoRehab motor-driven 5-DOF upper-limb exoskeleton",
    "motor3": "ExoRehab motor-driven 5-DOF upper-limb exoskeleton, wrist locked (3 DOF)",
}
# session state -> Procedure.status (R4 event-status)
PROCEDURE_STATUS = {
    "created": "preparation",
    "running": "in-progress",
    "paused": "on-hold",
    "stopped": "completed",
    "estopped": "stopped",
    "faulted": "stopped",
    "interrupted": "stopped",
    "cancelled": "not-done",
}
# end reason -> Procedure.status
END_REASON_STATUS = {
    "completed": "completed",
    "stopped": "completed",
    "safety_stop": "stopped",
    "estop": "stopped",
    "fault": "stopped",
    "interrupted": "stopped",
    "cancelled": "not-done",
}
END_REASON_DISPLAY = {
    "completed": "Completed (planned duration reached)",
    "stopped": "Stopped by the therapist",
    "safety_stop": "Stopped by the safety supervisor",
    "estop": "Emergency stop",
    "fault": "Fault",
    "interrupted": "Interrupted",
    "cancelled": "Cancelled before it started",
}
# the report's units (backend.exports.report.GAINS) in UCUM
UCUM_OF = {"N/m": "N/m", "N·s/m": "N.s/m", "N": "N", "%": "%", "1/s": "/s", "": "1"}
SEX_TO_GENDER = {"female": "female", "male": "male", "other": "other", "unknown": "unknown"}

# --- clinical scales (backend.core.scales) ---
SCALE_SYSTEM = "urn:exorehab:fhir:clinical-scale"  # local code system: fma-ue, arat, mas
MAS_GRADE_SYSTEM = "urn:exorehab:fhir:mas-grade"  # local code system: 0, 1, 1+, 2, 3, 4
MAS_JOINT_SYSTEM = "urn:exorehab:fhir:mas-joint"  # local code system: backend.core.scales.MAS_JOINTS
SCALE_ID_SYSTEM = "urn:exorehab:clinical-scale"
#: Standard codings of each scale (LOINC), listed before the local code where one has been confirmed against
#: the LOINC database. None is listed yet: none could be confirmed from here (docs/fhir.md says what was looked
#: for and what is missing); a code is added only once confirmed, never guessed.
SCALE_STANDARD_CODES: dict[str, list[dict[str, str]]] = {"fma_ue": [], "arat": [], "mas": []}
SCALE_CODES = {
    "fma_ue": ("fma-ue", "Fugl-Meyer Assessment, upper extremity motor score (0-66 points)"),
    "arat": ("arat", "Action Research Arm Test total score (0-57 points)"),
    "mas": ("mas", "Modified Ashworth Scale grade"),
}
#: The grades in words (Bohannon and Smith 1987, the scale's own definitions, paraphrased).
MAS_GRADE_WORDS = {
    "0": "No increase in muscle tone",
    "1": "Slight increase in tone: a catch and release, or minimal resistance at the end of the range",
    "1+": "Slight increase in tone: a catch, then minimal resistance through less than half of the range",
    "2": "Marked increase in tone through most of the range; the part is still easily moved",
    "3": "Considerable increase in tone; passive movement is difficult",
    "4": "The part is rigid in flexion or extension",
}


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
    return {
        "coding": [{"system": DATA_ABSENT, "code": "not-applicable", "display": "Not Applicable"}],
        "text": reason or "not computed",
    }


def _metric_observation(
    name: str, value: Any, joint_names: list[str], reason: str | None, base: dict
) -> dict:
    info = METRICS[name]
    obs = dict(base)
    obs["code"] = {
        "coding": [{"system": METRIC_SYSTEM, "code": name, "display": info.label}],
        "text": info.label,
    }
    obs["note"] = [{"text": info.definition + (f" Source: {info.source}." if info.source != "-" else "")}]
    if info.per_joint:
        values = value if isinstance(value, list) else None
        if values is None:
            obs["dataAbsentReason"] = _absent(reason)
            return obs
        comps = []
        for i, v in enumerate(values):
            joint = joint_names[i] if i < len(joint_names) else f"joint_{i}"
            comp: dict[str, Any] = {
                "code": {
                    "coding": [
                        {
                            "system": METRIC_SYSTEM,
                            "code": f"{name}.{joint}",
                            "display": f"{info.label}, {joint}",
                        }
                    ],
                    "text": f"{info.label}, {joint}",
                }
            }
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


def _coding(system: str, code: str, display: str) -> dict:
    return {"coding": [{"system": system, "code": code, "display": display}], "text": display}


def _dose_observations(
    dose: Mapping[str, Any], joint_names: list[str], base: dict, sid: Any
) -> list[tuple[str, dict, str]]:
    """(fullUrl, Observation, display) of the dose: exercise duration (LOINC 55411-3) and the session dose."""
    from backend.exports.report import GAINS

    out = []
    running = _number(dose.get("running_s"))
    if running is not None:
        obs = dict(base)
        obs.update(
            {
                "id": f"{sid}-exercise-duration",
                "code": {
                    "coding": [
                        {"system": LOINC, "code": "55411-3", "display": "Exercise duration"},
                        {
                            "system": DOSE_SYSTEM,
                            "code": "running-time",
                            "display": "Running time of the training",
                        },
                    ],
                    "text": "Exercise duration (running time, pauses excluded)",
                },
                "valueQuantity": _quantity(round(running / 60.0, 6), "min"),
            }
        )
        comps = []
        for mode, secs in (dose.get("running_s_by_mode") or {}).items():
            num = _number(secs)
            if num is not None:
                comps.append(
                    {
                        "code": _coding(DOSE_SYSTEM, f"running-time.{mode}", f"Running time, {mode} mode"),
                        "valueQuantity": _quantity(round(num / 60.0, 6), "min"),
                    }
                )
        if comps:
            obs["component"] = comps
        out.append((_urn("session", sid, "dose", "duration"), obs, "Exercise duration"))

    comps = []
    for name, g in (dose.get("gains") or {}).items():
        if not isinstance(g, Mapping):
            continue
        info = GAINS.get(name, ("", "", name, name))
        unit = UCUM_OF.get(info[1], "1")
        for stat in ("mean", "min", "max"):
            value = g.get(stat)
            values = value if isinstance(value, list) else [value]
            for i, v in enumerate(values):
                num = _number(v)
                if num is None:
                    continue
                if isinstance(value, list):
                    axis = (
                        ("x", "y", "z")[i]
                        if name == "F_g" and len(values) == 3
                        else (joint_names[i].replace(" ", "_") if i < len(joint_names) else str(i))
                    )
                    code, display = f"gain.{name}.{axis}.{stat}", f"{name} ({info[2]}), {axis}, {stat}"
                else:
                    code, display = f"gain.{name}.{stat}", f"{name} ({info[2]}), {stat}"
                comps.append(
                    {
                        "code": _coding(
                            DOSE_SYSTEM,
                            code,
                            display + " (time-weighted over running time)" if stat == "mean" else display,
                        ),
                        "valueQuantity": _quantity(num, unit),
                    }
                )
    for key, code, display, unit in (
        ("balls_touched", "balls-touched", "Repetitions touched", "{count}"),
        ("balls_missed", "balls-missed", "Repetitions missed", "{count}"),
        ("patient_work_j", "patient-work", "Patient positive work", "J"),
        ("robot_work_j", "robot-work", "Robot positive work", "J"),
        ("changes", "changes", "Gain and mode changes", "{count}"),
    ):
        num = _number(dose.get(key))
        comp: dict[str, Any] = {"code": _coding(DOSE_SYSTEM, code, display)}
        if num is None:
            comp["dataAbsentReason"] = _absent("not in the session's log")
        else:
            comp["valueQuantity"] = _quantity(num, unit)
        comps.append(comp)
    obs = dict(base)
    obs.update(
        {
            "id": f"{sid}-dose",
            "code": _coding(DOSE_SYSTEM, "session-dose", "Rehabilitation training dose"),
            "component": comps,
        }
    )
    out.append((_urn("session", sid, "dose"), obs, "Rehabilitation training dose"))
    return out


def _end_reason_words(session: Any) -> str:
    from backend.exports.report import _Tr, end_reason_text

    return end_reason_text(session, _Tr("en"))


def patient_resource(patient: Any) -> dict:
    """The Patient: record number as identifier, name, gender, birth date."""
    pat: dict[str, Any] = {
        "resourceType": "Patient",
        "id": str(_get(patient, "id")),
        "identifier": [{"system": RECORD_NUMBER_SYSTEM, "value": str(_get(patient, "record_number"))}],
        "name": [{"text": str(_get(patient, "name"))}],
    }
    gender = SEX_TO_GENDER.get(_get(patient, "sex") or "")
    if gender:
        pat["gender"] = gender
    if _get(patient, "birth_date"):
        pat["birthDate"] = _date(_get(patient, "birth_date"))
    return pat


def practitioner_resource(user: Any) -> dict:
    """The Practitioner of a user (therapist): username as identifier, full name."""
    return {
        "resourceType": "Practitioner",
        "id": str(_get(user, "id")),
        "identifier": [{"system": USER_SYSTEM, "value": str(_get(user, "username"))}],
        "name": [{"text": str(_get(user, "full_name") or _get(user, "username"))}],
    }


def device_resource(device_code: str, plant_kind: str) -> dict:
    """The Device: the exoskeleton model, simulated or hardware (fullUrl `_urn("device", code, plant)`)."""
    return {
        "resourceType": "Device",
        "id": f"{device_code}-{plant_kind}",
        "status": "active",
        "deviceName": [
            {"name": DEVICE_NAMES.get(device_code, device_code), "type": "user-friendly-name"},
            {"name": device_code, "type": "model-name"},
        ],
        "type": {
            "text": "Upper-limb rehabilitation exoskeleton"
            + (" (MuJoCo simulation)" if plant_kind == "sim" else " (hardware)")
        },
    }


def session_bundle(
    patient: Any,
    therapist: Any,
    session: Any,
    metrics: Mapping[str, Any] | None,
    assessment: Any = None,
) -> dict:
    """The FHIR R4 Bundle (a JSON-ready dict) of one session with its outcome metrics.

    patient / therapist / session: `backend.core.models` rows (Patient, User, TrainingSession) or dicts with the
    same field names; metrics: `outcomes.metrics.compute_session_metrics` output (None before the session ended:
    then only the Patient, Practitioner, Device and Procedure are exported). An assessment session's Procedure
    is coded as its protocol's assessment; `assessment`: its stored result, exported after the Procedure as the
    patient bundle exports it (`assessment_observation`) and listed in the panel. An assessment session carries
    none of the training outcome metrics but its duration (`ASSESSMENT_SESSION_METRICS`): they measure tracking
    of a training path the assessment does not have, and two of them share names with its own figures
    (path_length_ratio, sparc) while measuring something else; its dose stays.
    """
    sid = _get(session, "id")
    pid = _get(patient, "id")
    uid = _get(therapist, "id")
    device_code = _get(session, "device") or "unknown"
    urls = {
        "patient": _urn("patient", pid),
        "practitioner": _urn("user", uid),
        "device": _urn("device", device_code, _get(_get(session, "config", {}), "plant", "sim")),
        "procedure": _urn("session", sid),
        "panel": _urn("session", sid, "panel"),
    }
    entries: list[dict] = []

    entries.append({"fullUrl": urls["patient"], "resource": patient_resource(patient)})
    entries.append({"fullUrl": urls["practitioner"], "resource": practitioner_resource(therapist)})

    plant_kind = _get(_get(session, "config", {}) or {}, "plant", None) or "sim"
    entries.append({"fullUrl": urls["device"], "resource": device_resource(device_code, plant_kind)})

    state = _get(session, "state") or "created"
    reason = _get(session, "end_reason")
    started, ended = _instant(_get(session, "started_at")), _instant(_get(session, "ended_at"))
    proc: dict[str, Any] = {
        "resourceType": "Procedure",
        "id": str(sid),
        "identifier": [{"system": SESSION_SYSTEM, "value": str(sid)}],
        "status": END_REASON_STATUS.get(reason) or PROCEDURE_STATUS.get(state, "unknown"),
        "code": {"text": "Robot-assisted upper-limb rehabilitation training session"},
        "subject": {"reference": urls["patient"]},
        "performer": [{"actor": {"reference": urls["practitioner"]}}],
        "usedReference": [{"reference": urls["device"]}],
        "note": [
            {
                "text": f"Device {device_code}, mode {_get(session, 'mode')}, controller "
                f"{_get(session, 'controller') or 'default'}, final state {state}."
                + (f" Reason: {_get(session, 'fault_reason')}" if _get(session, "fault_reason") else "")
            }
        ],
    }
    if reason in END_REASON_STATUS:
        words = _end_reason_words(session)
        concept = {
            "coding": [{"system": END_REASON_SYSTEM, "code": reason, "display": END_REASON_DISPLAY[reason]}],
            "text": words,
        }
        proc["outcome"] = concept
        if END_REASON_STATUS[reason] != "completed":
            proc["statusReason"] = concept
        proc["note"].append({"text": f"Why it ended: {words}."})
    elif state in ("estopped", "faulted", "interrupted"):
        proc["statusReason"] = {"text": str(_get(session, "fault_reason") or state)}
    dose = _get(session, "dose")
    if isinstance(dose, Mapping) and dose.get("running_s") is not None:
        gains = "; ".join(
            f"{k} mean {v.get('mean')} (min {v.get('min')}, max {v.get('max')})"
            for k, v in (dose.get("gains") or {}).items()
            if isinstance(v, Mapping)
        )
        proc["note"].append(
            {
                "text": f"Dose: running time {dose.get('running_s')} s "
                f"({', '.join(f'{m} {t} s' for m, t in (dose.get('running_s_by_mode') or {}).items())}); "
                f"balls touched {dose.get('balls_touched')}, missed {dose.get('balls_missed')}"
                + (f"; gains, time-weighted: {gains}" if gains else "")
                + "."
            }
        )
    protocol = ((_get(session, "config") or {}).get("assessment") or {}).get("protocol")
    if protocol:  # an assessment, not a training
        proc["code"] = _assessment_code(str(protocol))
        proc["note"][0]["text"] = (
            f"Device {device_code}, robotic assessment ({protocol}), robot transparent (active mode, no "
            f"assistance), final state {state}."
        )
    if started:
        proc["performedPeriod"] = {"start": started, **({"end": ended} if ended else {})}
    entries.append({"fullUrl": urls["procedure"], "resource": proc})
    assessment_member: list[dict] = []
    if assessment is not None:
        url = _urn("assessment", _get(assessment, "id"))
        performer = (urls["practitioner"], str(_get(therapist, "full_name") or _get(therapist, "username")))
        obs = assessment_observation(
            assessment, urls["patient"], urls["device"], urls["procedure"], performer
        )
        entries.append({"fullUrl": url, "resource": obs})
        assessment_member.append({"reference": url, "display": obs["code"]["text"]})

    if metrics:
        effective = (
            {"effectivePeriod": {"start": started, **({"end": ended} if ended else {})}} if started else {}
        )
        base: dict[str, Any] = {
            "resourceType": "Observation",
            "status": "final"
            if state in PROCEDURE_STATUS and PROCEDURE_STATUS[state] in ("completed", "stopped")
            else "preliminary",
            "category": [{"coding": [{"system": OBS_CATEGORY, "code": "therapy", "display": "Therapy"}]}],
            "subject": {"reference": urls["patient"]},
            "performer": [{"reference": urls["practitioner"]}],
            "device": {"reference": urls["device"]},
            "partOf": [{"reference": urls["procedure"]}],
            **effective,
        }
        joint_names = [str(j) for j in (metrics.get("joint_names") or [])]
        unavailable = metrics.get("unavailable") or {}
        members = list(assessment_member)
        for name in METRICS:
            if name not in metrics or (protocol and name not in ASSESSMENT_SESSION_METRICS):
                continue
            obs = _metric_observation(name, metrics[name], joint_names, unavailable.get(name), base)
            obs["id"] = f"{sid}-{name.replace('_', '-')}"
            url = _urn("session", sid, "metric", name)
            entries.append({"fullUrl": url, "resource": obs})
            members.append({"reference": url, "display": METRICS[name].label})
        if isinstance(dose, Mapping) and dose:
            for url, obs, display in _dose_observations(dose, joint_names, base, sid):
                entries.append({"fullUrl": url, "resource": obs})
                members.append({"reference": url, "display": display})
        panel = dict(base)
        panel.update(
            {
                "id": f"{sid}-panel",
                "code": {
                    "coding": [
                        {
                            "system": METRIC_SYSTEM,
                            "code": "session-outcome-panel",
                            "display": "Rehabilitation session outcome panel",
                        }
                    ],
                    "text": "Rehabilitation session outcome panel",
                },
                "hasMember": members,
            }
        )
        entries.insert(4, {"fullUrl": urls["panel"], "resource": panel})

    return {
        "resourceType": "Bundle",
        "id": f"exorehab-session-{sid}",
        "type": "collection",
        "timestamp": _instant(
            _get(session, "ended_at") or _get(session, "created_at") or dt.datetime.now(dt.UTC)
        ),
        "entry": entries,
    }


def _words(code: str) -> str:
    return code.replace("_", " ")


def scale_observation(row: Any, patient_url: str, performer: tuple[str, str] | None) -> dict:
    """One clinical scale score as an Observation (category survey): FMA-UE and ARAT as `valueInteger` (points),
    a MAS grade as `valueCodeableConcept` in `urn:exorehab:fhir:mas-grade` (so 1+ stays 1+) with the joint as
    `bodySite`. `status` is `amended` after a correction, else `final`; `effectiveDateTime` is the assessment
    date; `performer` is who recorded it ((fullUrl, name), or None)."""
    scale = _get(row, "scale")
    code, display = SCALE_CODES[scale]
    rid = _get(row, "id")
    obs: dict[str, Any] = {
        "resourceType": "Observation",
        "id": f"scale-{rid}",
        "identifier": [{"system": SCALE_ID_SYSTEM, "value": str(rid)}],
        "status": "amended" if _get(row, "corrected_at") else "final",
        "category": [{"coding": [{"system": OBS_CATEGORY, "code": "survey", "display": "Survey"}]}],
        "code": {
            "coding": [
                *SCALE_STANDARD_CODES[scale],
                {"system": SCALE_SYSTEM, "code": code, "display": display},
            ],
            "text": display,
        },
        "subject": {"reference": patient_url},
        "effectiveDateTime": _date(_get(row, "assessed_on")),
    }
    issued = _instant(_get(row, "corrected_at") or _get(row, "created_at"))
    if issued:
        obs["issued"] = issued
    if performer is not None:
        obs["performer"] = [{"reference": performer[0], "display": performer[1]}]
    if scale == "mas":
        grade = str(_get(row, "grade"))
        obs["valueCodeableConcept"] = {
            "coding": [
                {"system": MAS_GRADE_SYSTEM, "code": grade, "display": MAS_GRADE_WORDS.get(grade, grade)}
            ],
            "text": f"MAS {grade}",
        }
        joint = str(_get(row, "joint"))
        obs["bodySite"] = {
            "coding": [{"system": MAS_JOINT_SYSTEM, "code": joint, "display": _words(joint)}],
            "text": _words(joint),
        }
    else:
        obs["valueInteger"] = int(_get(row, "points"))
    if _get(row, "note"):
        obs["note"] = [{"text": str(_get(row, "note"))}]
    return obs


def _assessment_code(protocol: str) -> dict:
    """The Procedure code of an assessment session (the project's own: no standard code is confirmed)."""
    from backend.exports.assessments import PROTOCOLS

    words = PROTOCOLS.get(protocol, (protocol,))[0]
    return {
        "coding": [
            {
                "system": ASSESSMENT_SYSTEM,
                "code": f"{protocol}-assessment",
                "display": f"Robotic assessment: {words}",
            }
        ],
        "text": f"Robotic upper-limb assessment: {words}",
    }


def _assessment_procedure(row: Any, session: Any, patient_url: str, device_url: str) -> dict:
    """The assessment session as a Procedure, with the fullUrl and id `session_bundle` gives it."""

    sid = _get(row, "session_id")
    protocol = str(_get(row, "protocol"))
    reason = _get(session, "end_reason")
    state = _get(session, "state")
    status = (
        END_REASON_STATUS.get(reason)
        or PROCEDURE_STATUS.get(state or "")
        or ("completed" if _get(row, "completed", True) else "stopped")
    )
    proc: dict[str, Any] = {
        "resourceType": "Procedure",
        "id": str(sid),
        "identifier": [{"system": SESSION_SYSTEM, "value": str(sid)}],
        "status": status,
        "code": _assessment_code(protocol),
        "subject": {"reference": patient_url},
        "usedReference": [{"reference": device_url}],
    }
    started = _instant(_get(session, "started_at") or _get(row, "assessed_at"))
    ended = _instant(_get(session, "ended_at"))
    if started:
        proc["performedPeriod"] = {"start": started, **({"end": ended} if ended else {})}
    return proc


def assessment_observation(
    row: Any, patient_url: str, device_url: str, procedure_url: str, performer: tuple[str, str] | None = None
) -> dict:
    """One stored assessment result (`backend.core.models.Assessment`) as a panel Observation (category exam)
    with one component per key figure (`backend.exports.assessments.figures`), in UCUM units, coded in the
    project's `urn:exorehab:fhir:assessment` (no standard code is confirmed for a robot's assessment): `rom.<joint>`
    (deg), `workspace.area` (m2), `workspace.volume` (m3), `reaching.<metric>` (the median over the trials;
    with `reaching.trials` and `reaching.targets-reached`). `partOf` is the session's Procedure; a figure the
    protocol could not measure carries `dataAbsentReason`. No referenceRange: no healthy-adult range is cited."""
    from backend.exports.assessments import PROTOCOLS, REFERENCE_BANDS, figures

    rid = _get(row, "id")
    protocol = str(_get(row, "protocol"))
    words = PROTOCOLS.get(protocol, (protocol,))[0]
    comps: list[dict[str, Any]] = []
    for f, joint, value in figures(row):
        if joint is not None:
            j = joint.replace(" ", "_")
            code, display = f"{protocol}.{j}", f"{f.words[0]}, {joint.replace('_', ' ')}"
        else:
            code, display = f"{protocol}.{f.code}", f.words[0]
        comp: dict[str, Any] = {"code": _coding(ASSESSMENT_SYSTEM, code, display)}
        num = _number(value)
        if num is None:
            comp["dataAbsentReason"] = _absent("not measured")
        else:
            comp["valueQuantity"] = _quantity(num, f.ucum)
        band = REFERENCE_BANDS.get((protocol, f.key))
        if band is not None:
            comp["referenceRange"] = [
                {"low": _quantity(band[0], f.ucum), "high": _quantity(band[1], f.ucum), "text": band[2]}
            ]
        comps.append(comp)
    results = _get(row, "results") or {}
    notes = []
    if protocol == "reaching":
        for key, code, display in (
            ("trials", "trials", "Trials"),
            ("targets_reached", "targets-reached", "Targets reached"),
        ):
            num = _number(results.get(key))
            if num is not None:
                comps.append(
                    {
                        "code": _coding(ASSESSMENT_SYSTEM, f"reaching.{code}", display),
                        "valueQuantity": _quantity(num, "{count}"),
                    }
                )
        notes.append("Reaching figures are the medians over the trials.")
    if not _get(row, "completed", True):
        notes.append("The protocol did not run to its end; the figures are of the trials it measured.")
    notes.append("No healthy-adult reference range is given: none could be cited from a published source.")
    obs: dict[str, Any] = {
        "resourceType": "Observation",
        "id": f"assessment-{rid}",
        "identifier": [{"system": ASSESSMENT_ID_SYSTEM, "value": str(rid)}],
        "status": "final",
        "category": [{"coding": [{"system": OBS_CATEGORY, "code": "exam", "display": "Exam"}]}],
        "code": _coding(ASSESSMENT_SYSTEM, f"{protocol}-panel", f"Robotic assessment: {words}"),
        "subject": {"reference": patient_url},
        "device": {"reference": device_url},
        "partOf": [{"reference": procedure_url}],
        "effectiveDateTime": _instant(_get(row, "assessed_at")),
        "component": comps,
        "note": [{"text": n} for n in notes],
    }
    issued = _instant(_get(row, "created_at"))
    if issued:
        obs["issued"] = issued
    if performer is not None:
        obs["performer"] = [{"reference": performer[0], "display": performer[1]}]
    return obs


def patient_scales_bundle(
    patient: Any,
    scales: Any,
    users: Mapping[int, Any],
    assessments: Any = (),
    sessions: Mapping[int, Any] | None = None,
) -> dict:
    """A FHIR R4 Bundle (type collection) of the patient's clinical scale scores and robotic assessment results:
    the Patient, the Practitioner of each user who recorded a score or ran an assessment (`users`: id -> row),
    one Observation per score (`scales`: ClinicalScale rows or dicts, withdrawn ones left out by the caller),
    oldest first; then per assessment (`assessments`: Assessment rows or dicts, oldest first) the Device it ran
    on, its session as a Procedure (`sessions`: session id -> TrainingSession row, for its state, times, plant
    and therapist) and the result (`assessment_observation`)."""
    pid = _get(patient, "id")
    patient_url = _urn("patient", pid)
    entries: list[dict] = [{"fullUrl": patient_url, "resource": patient_resource(patient)}]
    performers: dict[int, tuple[str, str]] = {}
    for uid, user in users.items():
        url = _urn("user", uid)
        performers[uid] = (url, str(_get(user, "full_name") or _get(user, "username")))
        entries.append({"fullUrl": url, "resource": practitioner_resource(user)})
    for row in scales:
        obs = scale_observation(row, patient_url, performers.get(_get(row, "recorded_by_id")))
        entries.append({"fullUrl": _urn("clinical-scale", _get(row, "id")), "resource": obs})
    sessions = sessions or {}
    devices: set[str] = set()
    for row in assessments:
        sid = _get(row, "session_id")
        session = sessions.get(sid)
        code = str(_get(row, "device") or _get(session, "device") or "unknown")
        plant = (_get(session, "config") or {}).get("plant") or "sim"
        device_url = _urn("device", code, plant)
        if device_url not in devices:
            devices.add(device_url)
            entries.append({"fullUrl": device_url, "resource": device_resource(code, plant)})
        proc_url = _urn("session", sid)
        performer = performers.get(_get(session, "therapist_id"))
        if proc_url not in {x["fullUrl"] for x in entries}:
            proc = _assessment_procedure(row, session, patient_url, device_url)
            if performer is not None:
                proc["performer"] = [{"actor": {"reference": performer[0]}}]
            entries.append({"fullUrl": proc_url, "resource": proc})
        obs = assessment_observation(row, patient_url, device_url, proc_url, performer)
        entries.append({"fullUrl": _urn("assessment", _get(row, "id")), "resource": obs})
    return {
        "resourceType": "Bundle",
        "id": f"exorehab-patient-{pid}-scales",
        "type": "collection",
        "timestamp": _instant(dt.datetime.now(dt.UTC)),
        "entry": entries,
    }


def validate_bundle(bundle: Mapping[str, Any]) -> Any:
    """Parse the bundle with fhir.resources (R4B models); raises pydantic's ValidationError when invalid."""
    from fhir.resources.R4B.bundle import Bundle

    return Bundle.model_validate(dict(bundle))
