"""Where an arm starts (`[start]`, sim.start) and the metric window (`metrics_from_s`), offline and in a live
session's loop: one rule for both."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.scenario import ScenarioError, load_scenario, run_scenario
from sim.session import SessionCore, SpecError

PAM_ACTIVE = {"device": "pam3", "mode": "active", "duration_s": 0.3, "trajectory": {"kind": "line"}}


def first_deviation_m(res) -> float:
    s = res.samples
    return float(np.linalg.norm(s["x_ee"][0] - s["x0"][0]))


def test_a_pam_arm_starts_on_its_stops_by_default_and_on_the_path_when_asked():
    rest = run_scenario(PAM_ACTIVE)
    path = run_scenario({**PAM_ACTIVE, "start": {"pose": "path"}})
    # on its stops the hand is far from the path (0.37 m for this line); placed on it, the hand starts there
    assert first_deviation_m(rest) > 0.2
    assert first_deviation_m(path) < 0.01


def test_a_pam_arm_placed_on_the_path_is_filled_first_and_trains_without_a_stop():
    """Vented muscles hold no pose: a PAM arm put on the path fell 0.1 m off it and the deviation stop ended
    the session 0.155 s in. Placed, it is brought there with its muscles filled before the run."""
    res = run_scenario(
        {**PAM_ACTIVE, "duration_s": 1.5, "start": {"pose": "path"}, "patient": {"profile": "moderate"}}
    )
    assert res.metrics["completed"], res.metrics["safety_events"]
    assert not res.metrics["safety_events"]
    assert first_deviation_m(res) < 0.005
    assert float(np.max(res.samples["deviation_m"])) < 0.05
    assert res.samples["t_s"][0] == 0.0  # the run's clock starts once the arm is there
    start = next(e for e in res.events if e["kind"] == "state.running")
    assert start["data"]["placement"]["pose"] == "path"
    assert 0 <= start["data"]["placement"]["error_deg"] < 3.0


def test_placing_a_pam_arm_feeds_the_watchdog_and_a_trip_is_a_refusal_naming_start():
    """The placement runs before any client can send a heartbeat: a live session's short watchdog must not
    stop it. A guard that does trip (here the overspeed guard of joints rated very slow) refuses the session
    on its `start`, naming the guard, not with a server error."""
    spec = {
        "device": "pam3",
        "mode": "active",
        "controller": "mfasmc",
        "trajectory": {"kind": "line"},
        "params": {},
        "start": {"pose": "path"},
        "safety": {"heartbeat_timeout_s": 1.0},
        "game": {"enabled": False},
        "virtual_patient": {"profile": "moderate"},
    }
    core = SessionCore(spec)
    try:
        assert core.placement is not None and core.placement["error_deg"] < 3.0
        core.start()
        for _ in range(200):
            core.step()
        assert core.state == "running"  # the session's own watchdog starts at its start
    finally:
        core.close()
    # joints rated at 0.02 rad/s: the way from the stops trips the overspeed guard, and the session is refused
    slow = {"heartbeat_timeout_s": 1.0, "qdot_max_rad_s": [0.02] * 3, "overspeed_trip_factor": 1.0}
    with pytest.raises(SpecError) as err:
        SessionCore({**spec, "safety": slow})
    assert err.value.field == "start"
    assert "could not be brought to its start pose" in err.value.message and "rad/s" in err.value.message


def test_a_motor_arm_placed_is_held_by_its_drives_until_the_mode_takes_over():
    """A placed motor arm starts on the torque that holds it (gravity), not on zero torque: it fell for 40 ms
    at up to 0.8 rad/s while the mode's bumpless start held a zero command."""
    res = run_scenario(
        {"device": "motor5", "mode": "active", "duration_s": 0.1, "trajectory": {"kind": "line"}}
    )
    s = res.samples
    assert float(np.max(np.abs(s["qdot"]))) < 0.02
    assert float(np.max(np.abs(s["x_ee"] - s["x_ee"][0]))) < 2e-4
    np.testing.assert_allclose(s["u_applied"][0], s["u_applied"][1], atol=1e-9)  # held, not ramped from 0
    assert float(np.max(np.abs(s["u_applied"][0]))) > 1.0  # a 5-joint arm's gravity torque, N m


def test_joints_pose_starts_at_q0_deg_and_a_bad_start_names_the_key():
    res = run_scenario(
        {
            "device": "motor3",
            "mode": "passive",
            "duration_s": 0.05,
            "trajectory": {"kind": "hold", "angles_deg": [20, 30, 40]},
            "start": {"pose": "joints", "q0_deg": [10, 20, 30]},
        }
    )
    np.testing.assert_allclose(np.degrees(res.samples["q"][0]), [10, 20, 30], atol=1e-6)
    for start, match in [
        ({"pose": "fly"}, "start.pose"),
        ({"pose": "joints"}, "start.q0_deg is required"),
        ({"pose": "joints", "q0_deg": [10, 20]}, "start.q0_deg must be a list of 3"),
        ({"pose": "joints", "q0_deg": [10, 20, 900]}, r"start.q0_deg\[2\]"),
        ({"pose": "path", "q0_deg": [1, 2, 3]}, "goes with pose"),
        ({"where": "path"}, "unknown key start.where"),
    ]:
        with pytest.raises(ScenarioError, match=match):
            load_scenario({"device": "motor3", "start": start})


def test_an_offline_run_and_a_live_sessions_loop_start_alike():
    """The same start table gives the same first pose offline (sim.scenario) and live (the session loop)."""
    for start in ({}, {"pose": "path"}, {"pose": "joints", "q0_deg": [20, 30, 40]}):
        for device in ("pam3", "motor3"):
            traj = {"kind": "sine", "frequency_hz": 0.2, "amplitude_deg": 5, "offset_deg": 25}
            off = run_scenario(
                {"device": device, "mode": "passive", "duration_s": 0.01, "trajectory": traj, "start": start}
            )
            loop = SessionCore(
                {
                    "device": device,
                    "mode": "passive",
                    "trajectory": traj,
                    "params": {},
                    "start": start,
                    "safety": {"heartbeat_timeout_s": None},
                    "game": {"enabled": False},
                }
            )
            try:
                np.testing.assert_allclose(
                    loop.obs.q, off.samples["q"][0], atol=1e-12, err_msg=f"{device} {start}"
                )
            finally:
                loop.close()


def test_a_sessions_bad_start_is_a_spec_error_naming_start():
    with pytest.raises(SpecError) as err:
        SessionCore(
            {
                "device": "motor3",
                "mode": "passive",
                "trajectory": {"kind": "line"},
                "params": {},
                "start": {"pose": "joints", "q0_deg": [0, 0, 999]},
                "safety": {"heartbeat_timeout_s": None},
                "game": {"enabled": False},
            }
        )
    assert err.value.field == "start" and "q0_deg[2]" in err.value.message


def test_metrics_from_s_sets_the_window_and_the_json_says_it():
    base = {
        "device": "motor3",
        "mode": "passive",
        "duration_s": 1.0,
        "trajectory": {"kind": "sine", "frequency_hz": 0.5, "amplitude_deg": 10, "offset_deg": 30},
        # 5 deg off the reference's start: the passive mode's approach to it is a start transient
        "start": {"pose": "joints", "q0_deg": [25, 25, 25]},
    }
    whole = run_scenario(base).metrics
    late = run_scenario({**base, "metrics_from_s": 0.5}).metrics
    assert whole["window_s"] == [0.0, pytest.approx(1.0)]
    assert late["window_s"] == [0.5, pytest.approx(1.0)]
    # the start transient is outside the late window: its tracking error is smaller
    assert max(late["max_abs_error_deg"]) < max(whole["max_abs_error_deg"])
    assert late["simulated_s"] == whole["simulated_s"] == pytest.approx(1.0)
    with pytest.raises(ScenarioError, match="metrics_from_s = 1.0 must be less than duration_s"):
        load_scenario({**base, "metrics_from_s": 1.0})
    assert not math.isnan(late["rmse_deg"][0])
