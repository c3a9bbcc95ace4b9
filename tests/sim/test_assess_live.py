"""An assessment run inside the session core (`sim.assess.live`, spec `assessment`), stepped one control period at a
time as a live session steps it: the same results as the offline run (`sim.assess.run_assessment`, which runs this
same core), its instructions for the stream, its result event, its refusals. Short settings: about 2 s of CPU."""

from __future__ import annotations

import pytest

from sim.assess import run_assessment
from sim.session import SessionCore, SpecError

ROM = {"max_s": 1.0, "plateau_s": 0.4, "return_s": 0.6}
SPEC = {
    "device": "motor3",
    "mode": "active",
    "controller": "mfasmc",
    "params": {},
    "seed": 3,
    "virtual_patient": {"profile": "moderate"},
    "safety": {"heartbeat_timeout_s": None},
    "assessment": {"protocol": "rom", "options": ROM},
}


def _run(spec: dict, stop_after_s: float | None = None) -> tuple[SessionCore, list[dict]]:
    core = SessionCore(spec)
    core.start()
    events, frames = [], []
    while not core.done:
        core.step()
        if core.steps % 100 == 0:
            frames.append(core.frame()["assessment"])
        events += core.take_events()
        if stop_after_s is not None and core.t_s >= stop_after_s and core.state == "running":
            core.apply({"op": "stop"})
    events += core.take_events()
    core.close()
    core.frames = frames  # type: ignore[attr-defined]
    return core, events


def _same(live: dict, offline) -> bool:
    """The live result (the `assessment.result` event's data) and the offline one hold the same numbers."""
    off = offline.to_json()
    return all(live[k] == off[k] for k in ("results", "trials", "settings", "completed"))


def test_live_rom_equals_offline_and_publishes_its_instructions():
    core, events = _run(SPEC)
    assert core.end_reason == "completed"
    (result,) = [e["data"] for e in events if e["kind"] == "assessment.result"]
    offline = run_assessment("motor3", "rom", "moderate", seed=3, **ROM)
    assert result["completed"] and result["protocol"] == "rom"
    # offline is this same session in the same core (`sim.assess.assessment_spec`): equal to the last digit
    assert _same(result, offline)
    assert len(result["trials"]) == 3
    steps = [e["data"] for e in events if e["kind"] == "assessment.instruction"]
    assert [s["step"] for s in steps[:3]] == ["move", "move", "return"]
    assert steps[0]["joint"] == "shoulder_abduction" and steps[0]["toward"] == "max"
    assert steps[-1]["step"] == "done" and steps[-1]["done"]
    shown = {(f["step"], f.get("joint")) for f in core.frames if f}  # type: ignore[attr-defined]
    from backend.api.stream_models import StreamAssessment  # the stream's documented frame (OpenAPI)

    for f in core.frames:  # type: ignore[attr-defined]
        if f:
            StreamAssessment.model_validate(f)
            assert not set(f) - set(StreamAssessment.model_fields), sorted(f)
    assert ("move", "elbow_flexion") in shown and ("return", "shoulder_flexion") in shown


def test_live_rom_on_a_pam_arm_is_approached_then_equals_offline():
    """A PAM arm cannot be placed at the centre posture: live as offline it starts on its stops and is brought
    there (passive, `rig.Approach`, 5 s) before the active chain takes over; offline runs this same session: the
    results are equal to the last digit."""
    core, events = _run({**SPEC, "device": "pam3"})
    assert core.end_reason == "completed"
    steps = [e["data"] for e in events if e["kind"] == "assessment.instruction"]
    assert steps[0]["step"] == "start" and steps[1]["step"] == "move" and steps[1]["since_s"] >= 5.0
    (result,) = [e["data"] for e in events if e["kind"] == "assessment.result"]
    offline = run_assessment("pam3", "rom", "moderate", seed=3, **ROM)
    assert result["completed"] and _same(result, offline)


def test_a_stopped_assessment_keeps_what_it_measured():
    from sim.session import CommandError

    core = SessionCore(SPEC)
    core.start()
    with pytest.raises(CommandError) as err:  # the robot stays transparent throughout
        core.apply({"op": "params", "params": {"K1": 200.0}})
    assert err.value.status == 409 and "transparent" in err.value.message
    core.close()
    core, events = _run(SPEC, stop_after_s=3.0)  # in the move of the second joint
    assert core.end_reason == "stopped"
    (result,) = [e["data"] for e in events if e["kind"] == "assessment.result"]
    assert result["completed"] is False
    assert [t["joint"] for t in result["trials"]] == ["shoulder_abduction", "shoulder_flexion"]


@pytest.mark.parametrize(
    "change, field",
    [
        ({"mode": "passive"}, "mode"),
        ({"trajectory": {"kind": "line"}}, "trajectory"),
        ({"controller": "pid"}, "controller"),
        (
            {"device": "pam3", "assessment": {"protocol": "reaching", "options": {"distance_m": 0.3}}},
            "assessment.options.distance_m",
        ),
        ({"assessment": {"protocol": "balance"}}, "assessment.protocol"),
        (
            {"assessment": {"protocol": "rom", "options": {"distance_m": 0.1}}},
            "assessment.options.distance_m",
        ),
        ({"assessment": {"protocol": "rom", "options": {"max_s": -1}}}, "assessment.options.max_s"),
        ({"assessment": {"protocol": "rom", "extra": 1}}, "assessment.extra"),
        ({"virtual_patient": {"profile": "nobody"}}, "virtual_patient"),
        ({"start": {"pose": "path"}}, "start"),
    ],
)
def test_refusals_name_the_field(change, field):
    with pytest.raises(SpecError) as err:
        SessionCore({**SPEC, **change}).close()
    assert err.value.field == field, err.value
