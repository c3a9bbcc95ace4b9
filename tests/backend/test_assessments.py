"""Robotic assessments run live and stored: `POST /sessions` with `"kind": "assessment"` runs the protocol in the
session core (`sim.assess.live`) on the simulated device with the virtual patient; its result is stored and
listed by `GET /patients/{id}/assessments`. The live runs are short (every protocol takes shortened settings)
and run side by side on SQLite; the list route runs on both databases."""

from __future__ import annotations

import datetime as dt
import math

import pytest

from tests.backend.runtime.conftest import wait_for

API = "/api/v1"
SHORT = {
    "rom": {"max_s": 1.0, "plateau_s": 0.4, "return_s": 0.6},
    "workspace": {"max_s": 0.8, "plateau_s": 0.4, "return_s": 0.6},
    "reaching": {"repetitions": 1, "hold_s": [0.3, 0.4], "reach_max_s": 1.2, "return_s": 0.8},
}
# live and offline are the same assessment session in the same session core (`sim.assess.assessment_spec`), the one
# paced to the clock, the other stepped as fast as it goes: the same plant, patient, seed and protocol steps give the
# same numbers to the last digit


def _body(patient_id: int, protocol: str, **extra) -> dict:
    return {
        "patient_id": patient_id,
        "kind": "assessment",
        "protocol": protocol,
        "device": "motor3",
        "seed": 3,
        "virtual_patient": {"profile": "moderate"},
        "assessment_options": SHORT[protocol],
        **extra,
    }


def _numbers(d, pre=""):
    """Every number in a nested result, by its path."""
    if isinstance(d, dict):
        return {k: v for key, x in d.items() for k, v in _numbers(x, f"{pre}.{key}").items()}
    if isinstance(d, list):
        return {k: v for i, x in enumerate(d) for k, v in _numbers(x, f"{pre}[{i}]").items()}
    return {pre: d} if isinstance(d, (int, float)) and not isinstance(d, bool) else {}


@pytest.mark.parametrize("db_kind", ["sqlite"])
def test_live_assessments_store_results_equal_to_offline(client, therapist_headers, make_patient, app):
    from sim.assess import run_assessment

    pid = make_patient(therapist_headers)["id"]
    sids = {}
    for protocol in SHORT:
        r = client.post(f"{API}/sessions", json=_body(pid, protocol), headers=therapist_headers)
        assert r.status_code == 201, r.text
        assert r.json()["kind"] == "assessment" and r.json()["protocol"] == protocol
        sids[protocol] = r.json()["id"]
    for sid in sids.values():
        assert client.post(f"{API}/sessions/{sid}/start", headers=therapist_headers).status_code == 200
    mgr = app.state.session_manager

    def ended():  # the polling is the sessions' heartbeat too
        for sid in sids.values():
            client.get(f"{API}/sessions/{sid}", headers=therapist_headers)
        return not any(mgr.is_live(s) for s in sids.values())

    wait_for(ended, timeout_s=120, what="the assessments to end")
    page = wait_for(
        lambda: (
            (p := client.get(f"{API}/patients/{pid}/assessments", headers=therapist_headers).json())["total"]
            == 3
            and p
        ),
        timeout_s=30,
        what="three stored results",
    )
    assert [i["assessed_at"] for i in page["items"]] == sorted(
        (i["assessed_at"] for i in page["items"]), reverse=True
    )
    for item in page["items"]:
        protocol = item["protocol"]
        session = client.get(f"{API}/sessions/{item['session_id']}", headers=therapist_headers).json()
        assert session["end_reason"] == "completed" and item["session_id"] == sids[protocol]
        assert item["completed"] and item["trials"]
        events = client.get(f"{API}/sessions/{sids[protocol]}/events", headers=therapist_headers).json()[
            "items"
        ]
        steps = [e["data"]["step"] for e in events if e["kind"] == "assessment.instruction"]
        assert steps[-1] == "done" and len(steps) > 3
        for path in ("metrics", "report", "fhir"):  # the session's other views take an assessment too
            r = client.get(f"{API}/sessions/{sids[protocol]}/{path}", headers=therapist_headers)
            assert r.status_code == 200, (protocol, path, r.text[:300])
        offline = run_assessment(
            "motor3", protocol, "moderate", seed=3, sizing=session["config"]["sizing"], **SHORT[protocol]
        )
        live_n, off_n = _numbers(item["results"]), _numbers(offline.to_json()["results"])
        assert set(live_n) == set(off_n), protocol
        differ = {k: (live_n[k], off_n[k]) for k in off_n if live_n[k] != off_n[k]}
        assert not differ, (protocol, differ)
        assert item["trials"] == offline.to_json()["trials"], protocol
    assert page["items"][0]["results"]  # and the protocols' own keys (DESIGN section 6)
    by = {i["protocol"]: i["results"] for i in page["items"]}
    assert set(by["rom"]["rom_deg"]) == {"shoulder_abduction", "shoulder_flexion", "elbow_flexion"}
    assert by["workspace"]["area_m2"] > 0 and by["workspace"]["volume_m3"] > 0
    assert by["reaching"]["sparc"]["median"] < 0 and math.isfinite(by["reaching"]["peak_speed_m_s"]["median"])


def _stored(app, patient_id: int, session_id: int, protocol: str, when: dt.datetime, **fields) -> int:
    from backend.core.models import Assessment

    with app.state.sessionmaker() as db:
        row = Assessment(
            patient_id=patient_id,
            session_id=session_id,
            protocol=protocol,
            device="motor3",
            completed=True,
            assessed_at=when,
            results={"n": 1},
            trials=[{"trial": 0}],
            settings={},
            **fields,
        )
        db.add(row)
        db.commit()
        return row.id


def test_list_newest_first_filtered_paged_and_scoped(
    client, therapist_headers, other_therapist_headers, make_patient, app
):
    from backend.core.models import SessionEvent, TrainingSession

    pid = make_patient(therapist_headers)["id"]
    t0 = dt.datetime(2026, 12, 1, 9, 0, tzinfo=dt.UTC)
    sids = []
    for _ in range(4):
        r = client.post(f"{API}/sessions", json=_body(pid, "rom"), headers=therapist_headers)
        assert r.status_code == 201, r.text
        sids.append(r.json()["id"])
    ids = [
        _stored(app, pid, sids[0], "rom", t0),
        _stored(app, pid, sids[1], "reaching", t0 + dt.timedelta(days=2)),
        _stored(app, pid, sids[2], "rom", t0 + dt.timedelta(days=1)),
    ]
    # an ended assessment session whose result the end hook never stored: the list stores it from its event
    with app.state.sessionmaker() as db:
        row = db.get(TrainingSession, sids[3])
        row.state, row.end_reason = "stopped", "stopped"
        row.started_at = t0 + dt.timedelta(days=3)
        db.add(
            SessionEvent(
                session_id=sids[3],
                seq=99,
                t_s=1.0,
                kind="assessment.result",
                message="",
                data={
                    "protocol": "rom",
                    "results": {"rom_deg": {"x": 1.0}},
                    "trials": [],
                    "completed": False,
                },
            )
        )
        db.commit()
    url = f"{API}/patients/{pid}/assessments"
    page = client.get(url, headers=therapist_headers).json()
    assert page["total"] == 4
    assert [i["session_id"] for i in page["items"]] == [sids[3], sids[1], sids[2], sids[0]]
    assert page["items"][0]["completed"] is False and page["items"][0]["results"] == {"rom_deg": {"x": 1.0}}
    again = client.get(url, headers=therapist_headers).json()
    assert again["total"] == 4  # stored once
    rom = client.get(url, params={"protocol": "rom"}, headers=therapist_headers).json()
    assert rom["total"] == 3 and {i["protocol"] for i in rom["items"]} == {"rom"}
    paged = client.get(url, params={"limit": 1, "offset": 1}, headers=therapist_headers).json()
    assert paged["total"] == 4 and [i["id"] for i in paged["items"]] == [ids[1]]
    assert client.get(url, headers=other_therapist_headers).status_code == 404
    for params, field in (
        ({"protocol": "balance"}, "protocol"),
        ({"limit": 0}, "limit"),
        ({"offset": -1}, "offset"),
    ):
        r = client.get(url, params=params, headers=therapist_headers)
        assert r.status_code == 422 and field in str(r.json()["detail"]), (params, r.text)
    assert client.get(f"{API}/patients/999999/assessments", headers=therapist_headers).status_code == 404


@pytest.mark.parametrize("db_kind", ["sqlite"])
@pytest.mark.parametrize(
    "change, field",
    [
        ({"protocol": None}, "protocol"),
        ({"trajectory": {"kind": "line"}}, "trajectory"),
        ({"mode": "passive"}, "mode"),
        ({"device": None}, "device"),
        ({"device": "pam3", "assessment_options": {"distance_m": 0.3}, "protocol": "reaching"}, "distance_m"),
        ({"plan_id": 1}, "plan_id"),
        ({"adaptation": {"adapt": ["K1"]}}, "adaptation"),
        ({"assessment_options": {"max_s": -1}}, "max_s"),
        ({"assessment_options": {"distance_m": 0.1}}, "distance_m"),
        ({"virtual_patient": {"profile": "nobody"}}, "virtual_patient"),
        ({"kind": "training", "mode": "active", "trajectory": {"kind": "line"}}, "protocol"),
    ],
)
def test_refusals_name_the_field(client, therapist_headers, make_patient, change, field):
    pid = make_patient(therapist_headers)["id"]
    r = client.post(f"{API}/sessions", json={**_body(pid, "rom"), **change}, headers=therapist_headers)
    assert r.status_code == 422, r.text
    assert field in str(r.json()["detail"]), r.text


def test_protocol_choices_are_the_simulations():
    from backend.core.models import ASSESSMENT_PROTOCOL_CHOICES
    from sim.assess import PROTOCOLS

    assert ASSESSMENT_PROTOCOL_CHOICES == PROTOCOLS
