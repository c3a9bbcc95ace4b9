"""A live session over the bridge: the session runtime (its own process, the test PD mode) drives the
pam3 emulator through `backend.bridge.factory:make_plant`; the emulator is killed mid-session and
the session faults with an event carrying the link counts, its samples kept."""
from __future__ import annotations

import json
import signal

import pytest

from tests.bridge.conftest import LENIENT
from tests.runtime.conftest import PASSIVE_BODY, wait_for

API = "/api/v1"


@pytest.mark.parametrize("db_kind", ["sqlite"], indirect=True)
def test_emulator_killed_mid_session_faults_it_with_an_event_and_keeps_its_data(
        app, request, emulator_process, monkeypatch, db_kind):
    emu = emulator_process("--device", "pam3", *LENIENT)
    monkeypatch.setenv("EXO_BRIDGE_ADDR", f"{emu.address[0]}:{emu.address[1]}")
    # only the emulator's death is under test here: 1 s link timeout against stalls of a shared machine
    monkeypatch.setenv("EXO_BRIDGE_OPTIONS", json.dumps({"link_timeout_s": 1.0}))
    app.state.session_factories = {"make_plant": "backend.bridge.factory:make_plant",
                                   "make_mode": "tests.runtime.fakes:make_mode"}
    c = request.getfixturevalue("client")        # after the factories: the runtime starts with the client
    h = request.getfixturevalue("therapist_headers")
    patient = request.getfixturevalue("make_patient")(h)
    r = c.post(f"{API}/sessions", json={**PASSIVE_BODY, "patient_id": patient["id"]}, headers=h)
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    assert c.post(f"{API}/sessions/{sid}/start", headers=h).status_code == 200
    wait_for(lambda: c.get(f"{API}/sessions/{sid}", headers=h).json()["steps_run"] > 1500, 30.0,
             what="1.5 s of the session over the bridge")
    assert "armed" in emu.names()
    emu.proc.send_signal(signal.SIGKILL)
    s = wait_for(lambda: (lambda j: j if j["state"] == "faulted" else None)(
        c.get(f"{API}/sessions/{sid}", headers=h).json()), 20.0, what="the session to fault")
    assert "no STATE" in s["fault_reason"] and "lost" in s["fault_reason"], s["fault_reason"]
    evs = c.get(f"{API}/sessions/{sid}/events", headers=h).json()["items"]
    fault = [e for e in evs if e["kind"] == "safety.plant_error"]
    assert fault and "BridgeLinkError" in fault[0]["message"] and "received" in fault[0]["message"]
    samples = c.get(f"{API}/sessions/{sid}/samples", params={"format": "json"}, headers=h).json()
    n = samples["n"]
    assert n >= 1500 and n == s["steps_run"], (n, s["steps_run"])          # every step is on record
    t = samples["data"]["t_s"]
    assert t[-1] == pytest.approx((n - 1) * 0.001)
