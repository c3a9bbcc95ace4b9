"""`GET /api/v1/meta` describes what the server knows from the one place each thing is defined, and the
parameter table (controllers.params) is the range the control laws themselves enforce."""

from __future__ import annotations

import math

import pytest

from controllers.modes import make_mode
from controllers.params import PARAMS
from sim.devices import kinematics, make_plant
from sim.session.states import END_REASONS, SESSION_STATES

API = "/api/v1"
#: defaults that are not numbers a therapist tunes (a unit choice, the DIM+AP's initial weights)
NOT_IN_TABLE = {"error_unit", "w0"}


@pytest.mark.parametrize("db_kind", ["sqlite"], indirect=True)
def test_meta_describes_devices_modes_parameters_states_and_limits(client, therapist_headers):
    assert client.get(f"{API}/meta").status_code == 401
    r = client.get(f"{API}/meta", headers=therapist_headers)
    assert r.status_code == 200, r.text
    m = r.json()
    devices = {d["name"]: d for d in m["devices"]}
    assert {n: d["dof"] for n, d in devices.items()} == {"motor3": 3, "motor5": 5, "pam3": 3}
    pam = devices["pam3"]
    assert pam["actuator_kind"] == "valve_voltage" and pam["u_unit"] == "V" and len(pam["joint_names"]) == 3
    assert all(lo < hi for lo, hi in zip(pam["q_min_deg"], pam["q_max_deg"], strict=True))
    assert "dim_ap" in pam["defaults"]["passive"] and "dim_ap" not in devices["motor5"]["defaults"]["passive"]
    assert devices["motor5"]["defaults"]["active"]["mfasmc"]["K1"] == 800.0
    assert m["session_states"] == list(SESSION_STATES) and m["end_reasons"] == list(END_REASONS)
    assert m["controllers"]["passive"] == ["pid", "dim_ap"] and "line" in m["trajectory_kinds"]["cartesian"]
    params = {p["name"]: p for p in m["parameters"]}
    assert params["K1"]["unit"] == "N/m" and params["K2"]["min_open"] and params["F_g"]["shape"] == "vector3"
    # every default a mode reports is described in the table (the web app needs its unit and range)
    for d in m["devices"]:
        for mode, by_ctrl in d["defaults"].items():
            for ctrl, defaults in by_ctrl.items():
                missing = set(defaults) - set(params) - NOT_IN_TABLE
                assert not missing, (d["name"], mode, ctrl, missing)
    limits = {s["name"]: s for s in m["safety_limits"]}
    assert limits["heartbeat_timeout_s"]["tighter"] == "down" and limits["deviation_stop"]["tighter"] == "on"
    assert limits["deviation_max_m"]["default"] == 0.10


def _mode_for(name: str):
    """(device, mode, controller) whose law takes parameter `name`."""
    laws = PARAMS[name].laws
    if "pid" in laws:
        return "motor3", "passive", "pid"
    if "dim_ap" in laws:
        return "pam3", "passive", "dim_ap"
    if name == "resistance_n":
        return "motor3", "resistance", "mfasmc"
    return "motor3", "active", "mfasmc"


# parameters whose valid range another parameter narrows (the law checks that itself): q < 1/T, epsilon below
# (2 - q T) delta / T, phi2_min below phi2_0
CROSS_CHECKED = {"q", "epsilon", "phi2_min"}


@pytest.mark.parametrize("name", sorted(n for n, p in PARAMS.items() if p.shape in ("scalar", "integer")))
def test_each_law_enforces_the_tables_range(name):
    p = PARAMS[name]
    device, mode, ctrl = _mode_for(name)
    plant = make_plant(device)
    desc, kin = plant.describe(), kinematics(device)

    def build(v):
        return make_mode(mode, ctrl, desc, {name: v}, kinematics=kin)

    beyond = p.hi + max(1.0, abs(p.hi) * 0.01) if p.shape != "integer" else p.hi + 1
    with pytest.raises(ValueError, match=name):
        build(beyond)
    below = p.lo - max(1.0, abs(p.lo) * 0.01) if p.shape != "integer" else p.lo - 1
    with pytest.raises(ValueError, match=name):
        build(below)
    if p.lo_open:
        with pytest.raises(ValueError, match=name):
            build(p.lo)
    if name not in CROSS_CHECKED:
        inside = p.lo if not p.lo_open else (p.lo + min(p.hi - p.lo, 1.0) * 0.5)
        if p.shape == "integer":
            inside = int(math.ceil(p.lo))
        build(inside)  # the table's own end (or just inside an open one) is accepted


@pytest.mark.parametrize("db_kind", ["sqlite"], indirect=True)
def test_guidance_presets_none_to_high_from_each_devices_defaults(client, therapist_headers):
    """Guidance in clinical terms (backend.api.meta.GUIDANCE_LEVELS): K1 from 0 to the mode's default for the
    device, K2 the default; within the parameter table's range; on the motor devices seed 001's 0, 200, 800."""
    m = client.get(f"{API}/meta", headers=therapist_headers).json()
    for d in m["devices"]:
        assert "passive" not in d["guidance_presets"]  # passive follows the path: no guidance to set
        for mode in ("active", "resistance"):
            presets = d["guidance_presets"][mode]["mfasmc"]
            default = d["defaults"][mode]["mfasmc"]
            assert [p["name"] for p in presets] == ["none", "low", "medium", "high"]
            k1 = [p["params"]["K1"] for p in presets]
            assert k1[0] == 0 and k1 == sorted(k1) and k1[-1] == default["K1"]
            assert all(p["params"]["K2"] == default["K2"] for p in presets)
            assert all(PARAMS["K1"].contains(v) for v in k1)
    motor = next(d for d in m["devices"] if d["name"] == "motor5")
    assert {p["name"]: p["params"]["K1"] for p in motor["guidance_presets"]["active"]["mfasmc"]} == {
        "none": 0,
        "low": 200,
        "medium": 400,
        "high": 800,
    }
