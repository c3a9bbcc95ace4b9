"""Robotic assessments offline (sim.assess, `exo assess`): distinct virtual patients, JSON shape, arguments.

The protocols run shortened (fewer repetitions, shorter holds and time limits) so that each test stays within
a few seconds of CPU; the CLI's defaults are the clinical protocol.
"""

from __future__ import annotations

import json
import math

import pytest

from backend.cli import main as exo
from sim.assess import AssessmentError, run_assessment

REACH_SHORT = {"repetitions": 1, "hold_s": (0.3, 0.4), "reach_max_s": 2.5, "return_s": 2.5}
WORKSPACE_SHORT = {"max_s": 3.5, "plateau_s": 0.6, "return_s": 2.5}
ROM_SHORT = {"max_s": 3.0, "plateau_s": 0.6, "return_s": 1.5}

# offline runs of whole protocols on two virtual patients: among the suite's longest (make test starts them early)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def reaching():
    return {
        p: run_assessment("motor3", "reaching", p, seed=3, **REACH_SHORT) for p in ("moderate", "weak_tremor")
    }


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    fig = tmp_path_factory.mktemp("assess") / "ws.png"
    out = {
        "moderate": run_assessment("motor3", "workspace", "moderate", seed=3, figure=fig, **WORKSPACE_SHORT),
        "weak_tremor": run_assessment("motor3", "workspace", "weak_tremor", seed=3, **WORKSPACE_SHORT),
    }
    return out, fig


def test_reaching_weak_tremor_is_slower_and_less_smooth(reaching):
    mod, weak = (reaching[p].results for p in ("moderate", "weak_tremor"))
    assert mod["peak_speed_m_s"]["median"] > weak["peak_speed_m_s"]["median"]
    assert mod["sparc"]["median"] > weak["sparc"]["median"]  # closer to 0 is smoother
    assert mod["movement_time_s"]["median"] < weak["movement_time_s"]["median"]
    assert mod["targets_reached"] > weak["targets_reached"]


def test_reaching_json_shape(reaching):
    out = reaching["moderate"].to_json()
    json.dumps(out, allow_nan=False)
    assert out["protocol"] == "reaching" and out["device"] == "motor3"
    assert len(out["trials"]) == 8 and sorted(t["target"] for t in out["trials"]) == list(range(8))
    for key in (
        "reaction_time_s",
        "movement_time_s",
        "path_length_ratio",
        "peak_speed_m_s",
        "initial_direction_error_deg",
        "sparc",
    ):
        s = out["results"][key]
        assert set(s) >= {"median", "iqr", "mean", "sd", "n"} and s["n"] >= 6
        assert s["iqr"][0] <= s["median"] <= s["iqr"][1]
        assert all(key in t for t in out["trials"])
    assert len(out["results"]["per_target"]) == 8
    r = out["results"]
    assert 0.1 < r["reaction_time_s"]["median"] < 1.0
    assert r["path_length_ratio"]["median"] >= 0.9
    assert r["sparc"]["median"] < 0


def test_reaching_order_is_seeded():
    a = run_assessment(
        "motor3",
        "reaching",
        "moderate",
        seed=5,
        repetitions=1,
        hold_s=(0.1, 0.1),
        reach_max_s=0.2,
        return_s=0.2,
    )
    b = run_assessment(
        "motor3",
        "reaching",
        "moderate",
        seed=6,
        repetitions=1,
        hold_s=(0.1, 0.1),
        reach_max_s=0.2,
        return_s=0.2,
    )
    order = [t["target"] for t in a.trials]
    assert sorted(order) == list(range(8))
    assert order != [t["target"] for t in b.trials]


def test_workspace_weak_tremor_reaches_less(workspace):
    out, fig = workspace
    mod, weak = out["moderate"].results, out["weak_tremor"].results
    assert mod["area_m2"] > weak["area_m2"] > 0
    assert mod["volume_m3"] > weak["volume_m3"] > 0
    # the patient's reach lies inside the device's workspace
    assert mod["area_m2"] <= mod["device_area_m2"] * 1.05 and mod["volume_m3"] < mod["device_volume_m3"]
    assert [t["direction"] for t in out["moderate"].trials][-1] == "up" and len(out["moderate"].trials) == 9
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out["moderate"].to_json()["figure"] == str(fig)


@pytest.mark.parametrize("device, least_deg", [("motor3", 10.0), ("pam3", 5.0)])
def test_rom_within_device_ranges(device, least_deg):
    """On the PAM arm too: it is brought from its stops to the start pose in passive mode and handed over
    (placed there vented, it fell past the overspeed trip within 0.3 s and the assessment ended empty)."""
    from sim.assess.protocols import longest_s

    out = run_assessment(device, "rom", "moderate", seed=1, **ROM_SHORT)
    assert out.completed and not [e for e in out.safety_events if e["kind"] == "overspeed"]
    assert out.simulated_s < longest_s("rom", ROM_SHORT, 3)
    names = ["shoulder_abduction", "shoulder_flexion", "elbow_flexion"]
    assert list(out.results["rom_deg"]) == names
    assert [t["joint"] for t in out.trials] == names
    for t in out.trials:
        assert t["device_min_deg"] <= t["min_deg"] <= t["start_deg"] <= t["max_deg"] <= t["device_max_deg"]
        assert math.isclose(t["rom_deg"], t["max_deg"] - t["min_deg"])
        assert t["rom_deg"] > least_deg


def test_bad_arguments_name_the_argument():
    with pytest.raises(AssessmentError, match="protocol"):
        run_assessment("motor3", "balance", "moderate")
    with pytest.raises(AssessmentError, match="patient"):
        run_assessment("motor3", "rom", "nobody")
    with pytest.raises(AssessmentError, match="repetitions"):
        run_assessment("motor3", "reaching", "moderate", repetitions=0)
    with pytest.raises(AssessmentError, match="unknown option 'distance_m' for rom"):
        run_assessment("motor3", "rom", "moderate", distance_m=0.1)
    # what the session core refuses (a SpecError) comes out naming run_assessment's argument
    with pytest.raises(AssessmentError, match="^params: unknown parameter 'K9'"):
        run_assessment("motor3", "rom", "moderate", params={"K9": 1.0})
    with pytest.raises(AssessmentError, match="^sizing: .*body_mass_kg"):
        run_assessment("motor3", "rom", "moderate", sizing={"body_mass_kg": 5.0})
    with pytest.raises(AssessmentError, match="^patient_overrides: unknown patient key 'bogus'"):
        run_assessment("motor3", "rom", "moderate", patient_overrides={"bogus": 1})
    with pytest.raises(AssessmentError, match="^patient_overrides: the profile"):
        run_assessment("motor3", "rom", "moderate", patient_overrides={"profile": "weak_tremor"})
    with pytest.raises(AssessmentError, match="^distance_m = 0.3: .*outside the pam3 workspace"):
        run_assessment("pam3", "reaching", "moderate", distance_m=0.3)


def test_a_protocol_still_running_past_its_longest_is_stopped(monkeypatch):
    """The session core is stepped at most the protocol's longest (`protocols.longest_s`): then stopped, the
    protocol returns what it measured."""
    import sim.assess.protocols as P

    monkeypatch.setattr(P, "longest_s", lambda protocol, options, dof: 1.0)
    out = run_assessment("motor3", "rom", "moderate", seed=1, **ROM_SHORT)
    assert not out.completed and out.simulated_s == pytest.approx(1.0, abs=0.01)
    assert [t["joint"] for t in out.trials] == ["shoulder_abduction"]


@pytest.mark.parametrize(
    "argv, word",
    [
        (["--device", "nope", "--protocol", "rom", "--patient", "moderate"], "device"),
        (["--device", "motor3", "--protocol", "rom", "--patient", "nobody"], "patient"),
        (["--device", "motor3", "--protocol", "rom", "--patient", "moderate", "--seed", "-1"], "seed"),
        (["--device", "motor3", "--protocol", "rom", "--patient", "moderate", "--figure", "x.png"], "figure"),
        (["--device", "motor3", "--protocol", "balance", "--patient", "moderate"], "--protocol"),
        (["--protocol", "rom", "--patient", "moderate"], "--device"),
    ],
)
def test_cli_bad_arguments_exit_2(argv, word, capsys):
    try:
        rc = exo(["assess", *argv])
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert word in err


def test_cli_json(capsys, monkeypatch):
    import sim.assess

    real = sim.assess.run_assessment
    # the clinical defaults take longer
    monkeypatch.setattr(sim.assess, "run_assessment", lambda *a, **kw: real(*a, **kw, **ROM_SHORT))
    assert (
        exo(["assess", "--device", "motor3", "--protocol", "rom", "--patient", "weak_tremor", "--json"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"protocol", "device", "results", "trials"}
    assert out["protocol"] == "rom" and out["device"] == "motor3"
    assert set(out["results"]["rom_deg"]) == {"shoulder_abduction", "shoulder_flexion", "elbow_flexion"}
    assert len(out["trials"]) == 3
