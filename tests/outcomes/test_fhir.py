"""The FHIR R4 export validates (fhir.resources R4B models) and is internally consistent."""
import datetime as dt

import numpy as np
import pytest

from backend import fhir
from sim import metrics as M

PATIENT = {"id": 3, "record_number": "MRN-0042", "name": "Ana <b>Li</b>", "sex": "female",
           "birth_date": dt.date(1958, 4, 2)}
THERAPIST = {"id": 9, "username": "tkim", "full_name": "T. Kim"}


def session(state="stopped", **kw):
    return {"id": 17, "device": "motor5", "mode": "active", "controller": "mfasmc", "state": state,
            "created_at": dt.datetime(2024, 5, 1, 9, 0), "started_at": dt.datetime(2024, 5, 1, 9, 1),
            "ended_at": dt.datetime(2024, 5, 1, 9, 11), "config": {}, **kw}


def metrics():
    n = 3000
    t = np.arange(n) / 1000
    q = np.stack([0.3 * np.sin(t), 0.1 * t, np.zeros(n)], axis=1)
    x = np.stack([0.1 * t, np.zeros(n), np.zeros(n)], axis=1)
    events = [{"kind": "game.spawn", "t_s": 0.5, "data": {"ball": 0}},
              {"kind": "game.touch", "t_s": 2.0, "data": {"ball": 0}}]
    return M.compute_session_metrics({"t_s": t, "q": q, "q_ref": q * 0.9, "x_ee": x, "x0": x, "s_m": x[:, 0]},
                                     events, 0.001, joint_names=["abduction", "flexion", "elbow"])


def test_bundle_validates_and_hangs_together():
    m = metrics()
    b = fhir.session_bundle(PATIENT, THERAPIST, session(), m)
    parsed = fhir.validate_bundle(b)
    kinds = [e.resource.__class__.__name__ for e in parsed.entry]
    assert kinds[:5] == ["Patient", "Practitioner", "Device", "Procedure", "Observation"]
    urls = {e["fullUrl"] for e in b["entry"]}
    assert len(urls) == len(b["entry"])

    def refs(node):
        if isinstance(node, dict):
            for k, v in node.items():
                if k == "reference":
                    yield v
                else:
                    yield from refs(v)
        elif isinstance(node, list):
            for v in node:
                yield from refs(v)

    assert set(refs(b)) <= urls                    # every reference resolves inside the bundle
    panel = b["entry"][4]["resource"]
    members = {r["reference"] for r in panel["hasMember"]}
    observations = [e for e in b["entry"][5:]]
    assert members == {e["fullUrl"] for e in observations}
    assert {o["resource"]["code"]["coding"][0]["code"] for o in observations} == {
        name for name in M.METRICS if name in m}
    for e in observations:
        obs = e["resource"]
        info = M.METRICS[obs["code"]["coding"][0]["code"]]
        quantities = [obs["valueQuantity"]] if "valueQuantity" in obs else [
            c["valueQuantity"] for c in obs.get("component", []) if "valueQuantity" in c]
        assert quantities or "dataAbsentReason" in obs, obs["code"]
        for qty in quantities:
            assert qty["system"] == "http://unitsofmeasure.org" and qty["code"] == info.unit
    rmse = next(e["resource"] for e in observations if e["resource"]["code"]["coding"][0]["code"] == "rmse_deg")
    assert [c["valueQuantity"]["value"] for c in rmse["component"]] == pytest.approx(m["rmse_deg"])
    assert rmse["component"][2]["code"]["text"].endswith("elbow")
    work = next(e["resource"] for e in observations
                if e["resource"]["code"]["coding"][0]["code"] == "patient_work_share_pct")
    assert "valueQuantity" not in work and "tau_h" in work["dataAbsentReason"]["text"] + str(work["note"])
    assert b["entry"][0]["resource"]["name"][0]["text"] == PATIENT["name"]   # JSON carries text as is
    assert b["entry"][3]["resource"]["status"] == "completed"
    assert b["entry"][3]["resource"]["performedPeriod"]["start"] == "2024-05-01T09:01:00Z"


def test_faulted_session_without_metrics_and_stable_ids():
    s = session("faulted", fault_reason="joint speed limit")
    b = fhir.session_bundle(PATIENT, THERAPIST, s, None)
    fhir.validate_bundle(b)
    assert [e["resource"]["resourceType"] for e in b["entry"]] == ["Patient", "Practitioner", "Device",
                                                                   "Procedure"]
    proc = b["entry"][3]["resource"]
    assert proc["status"] == "stopped" and proc["statusReason"]["text"] == "joint speed limit"
    assert fhir.session_bundle(PATIENT, THERAPIST, s, None) == b


def test_validator_is_strict_and_the_shape_is_r4_not_r5():
    from pydantic import ValidationError

    b = fhir.session_bundle(PATIENT, THERAPIST, session(), metrics())
    b["entry"][5]["resource"]["valueQuantity"]["value"] = "many"
    with pytest.raises(ValidationError):
        fhir.validate_bundle(b)
    # R5 renamed Procedure.performed[x] to occurrence[x]: our R4 Procedure is not an R5 one
    from fhir.resources.procedure import Procedure as R5Procedure

    proc = fhir.session_bundle(PATIENT, THERAPIST, session(), None)["entry"][3]["resource"]
    with pytest.raises(ValidationError):
        R5Procedure.model_validate(proc)
