"""Robotic assessments run offline on a virtual patient, the robot transparent (DESIGN section 6, `exo assess`).

    from sim.assess import run_assessment
    out = run_assessment("motor3", "reaching", "moderate", seed=0)
    out.to_json()   # {"protocol", "device", "patient", "seed", "settings", "results": {...}, "trials": [...], ...}

The robot is transparent: active mode (seed 001's MFA filter -> admittance -> MFASMC chain) with no
compensation force (F_g = 0), no guidance (K1 = 0) and the mode's K2, so the arm goes where the patient
pushes it and the patient holds their own arm up (sim.assess.rig: the virtual patient's strength against the
arm's weight is what ends a weak patient's reach). Every protocol starts at the same centre posture of the
device (`protocols.centre_pose`); the deviation stop is off (no training path to leave).

One driver: an offline assessment is an assessment session (`assessment_spec`: the spec's `assessment` table,
`sim.assess.live`) run in the session core (`sim.session.SessionCore`: plant, mode, safety supervisor, the
protocol's steps), started and stepped to its end as fast as it goes, as `sim.scenario.run_scenario` steps a
training session. A live assessment session runs the same core paced to the clock; the same settings (device,
sizing, patient, seed, options) give the same results to the last digit, live and offline.

Protocols (defaults are the clinical protocol; every number can be shortened for tests):

- `rom`: active range of motion per joint. For each joint in turn, from the centre posture, the patient moves
  the joint as far as they can toward its upper limit, then toward its lower limit, the other joints held
  at the centre posture; a direction ends when the joint has moved less than 0.5 deg in 1 s (or after 8 s).
  Results: `rom_deg` (joint name -> max - min reached, deg), `min_deg`, `max_deg`,
  `share_of_device_range`; trials: one per joint (min/max reached, the device's range, whether the device's
  range stopped it). The device's range bounds what can be measured: a ROM equal to it is "at least".
- `workspace`: the Armeo-style workspace assessment (Hocoma Armeo Spring / Power "A-Workspace": the patient
  reaches as far as they can in the horizontal plane and upward, the enclosed area and volume are the
  outcome). Here: from the centre, as far as possible in 8 horizontal directions (every 45 deg, 0 deg = +x,
  forward; 90 deg = +y) and straight up, each until the hand gains less than 5 mm in 1 s (or 8 s), back to
  the centre in between. Results: `area_m2` (convex hull of the horizontal trials' hand points projected on
  the horizontal plane), `volume_m3` (3-D convex hull of every reached hand point, scipy.spatial.ConvexHull),
  `reach_m` per direction, `device_area_m2` (the device's own workspace in a 4 cm band about the centre's
  height) and `device_volume_m3`, sampled over the joint ranges through the forward kinematics
  (sim.devices.kinematics), `volume_share`. Trials: one per direction (reach, farthest point, what limited it:
  `strength` (holding the arm took all of a joint's strength), `joint_range`, `effort`
  (the patient stopped gaining without either) or `time`). `figure=PATH` writes a PNG of the hulls against the device's workspace.
- `reaching`: Kinarm's visually guided reaching (Coderre et al. 2010, Stroke 41:e445 / Neurorehabil Neural
  Repair 24:528): centre-out to 8 targets 10 cm away in the horizontal plane (every 45 deg), 3 repetitions in
  a seeded random order (blocks of all 8), a random hold of 1.25-1.75 s at the centre before each target, up
  to 3 s to reach and 0.3 s held in the 1 cm target. Per trial (the hand low-passed like outcomes.metrics,
  zero-phase at SMOOTH_CUTOFF_HZ):
  - `reaction_time_s`: target appearance to movement onset; onset = the hand's speed toward the target first
    above 10 % of the trial's peak speed (and above 1.5 x what tremor and sway gave during the hold);
  - `movement_time_s`: onset to offset; offset = the first time after the peak speed that the hand is in
    the target and slower than 10 % of peak (else its first entry in the target, else the trial's end);
  - `path_length_ratio`: hand path length onset to offset over the straight start-to-target distance
    (outcomes.metrics.path_length_ratio), Kinarm's definition (Little et al. 2015, J NeuroEng Rehabil 12:78,
    Table 1): a hand that stops at the 1 cm target's rim reads just under 1;
  - `peak_speed_m_s`: largest hand speed onset to offset;
  - `initial_direction_error_deg`: angle between the line from the hand at onset to the target and the hand's
    displacement from onset to the end of the initial phase (the first speed minimum after the first peak,
    10 % hysteresis as in outcomes.metrics.count_speed_peaks);
  - `sparc`: spectral arc length of the speed profile onset to offset, resampled at SMOOTH_RATE_HZ
    (outcomes.metrics.sparc, Balasubramanian, Melendez-Calderon, Roby-Brami & Burdet 2015, J NeuroEng Rehabil
    12:112): <= 0, closer to 0 is smoother;
  - `speed_maxima_count` (Kinarm's "speed maxima count", outcomes.metrics.count_speed_peaks at 10 %), `reached`,
    `end_error_m`.
  Results: each metric summarised over the trials as {median, iqr: [q1, q3], mean, sd, n}, `per_target`
  (the medians per target), `targets_reached`.

Virtual patients (sim.patient.PROFILES) give distinct results through their intent force, tremor, pauses and
the strength model of sim.assess.rig; the reaction delay is added here (0.25 s, plus 1 s per unit of strength
fraction below 0.25, plus 0-0.1 s jitter: our model). No result is a clinical norm.

Must not import `backend`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.assess.rig import AssessmentError

if TYPE_CHECKING:
    from sim.session import SpecError

__all__ = [
    "PROTOCOLS",
    "AssessmentError",
    "AssessmentResult",
    "assessment_spec",
    "check_options",
    "run_assessment",
]

PROTOCOLS = ("rom", "workspace", "reaching")

# options each protocol takes (keyword arguments of its runner), for the error message of a bad one
_OPTIONS = {
    "rom": {"max_s", "plateau_s", "plateau_deg", "return_s"},
    "workspace": {"max_s", "plateau_s", "plateau_m", "return_s", "pace_m_s"},
    "reaching": {
        "repetitions",
        "distance_m",
        "target_radius_m",
        "hold_s",
        "reach_max_s",
        "return_s",
        "pace_m_s",
        "reaction_s",
    },
}


@dataclass
class AssessmentResult:
    protocol: str
    device: str
    patient: str
    seed: int
    results: dict
    trials: list
    settings: dict
    safety_events: list = field(default_factory=list)
    completed: bool = True
    simulated_s: float = 0.0
    wall_s: float = 0.0
    figure: str | None = None

    def to_json(self) -> dict:
        from sim.scenario import _jsonable

        return _jsonable(
            {
                "protocol": self.protocol,
                "device": self.device,
                "patient": self.patient,
                "seed": self.seed,
                "settings": self.settings,
                "results": self.results,
                "trials": self.trials,
                "safety_events": self.safety_events,
                "completed": self.completed,
                "simulated_s": self.simulated_s,
                "wall_s": self.wall_s,
                "figure": self.figure,
            }
        )


def check_options(protocol: str, options: dict) -> None:
    """A protocol's settings (`_OPTIONS`), checked: AssessmentError naming the option and what is valid."""
    if protocol not in PROTOCOLS:
        raise AssessmentError(f"protocol = {protocol!r} is not one of {', '.join(PROTOCOLS)}")
    unknown = sorted(set(options) - _OPTIONS[protocol])
    if unknown:
        raise AssessmentError(
            f"unknown option {unknown[0]!r} for {protocol} (valid: {', '.join(sorted(_OPTIONS[protocol]))})"
        )
    for k, v in options.items():
        vals = v if isinstance(v, (tuple, list)) else (v,)
        if not vals or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0
            for x in vals
        ):
            raise AssessmentError(f"{k} = {v!r} must be a non-negative number")
    if "hold_s" in options:
        h = options["hold_s"]
        if not isinstance(h, (tuple, list)) or len(h) != 2 or h[0] > h[1]:
            raise AssessmentError(f"hold_s = {h!r} must be [low, high] (s), low <= high")
    for k in ("max_s", "reach_max_s", "plateau_s", "return_s", "pace_m_s", "distance_m", "target_radius_m"):
        if k in options and not 0 < options[k] <= 600:
            raise AssessmentError(f"{k} = {options[k]!r} must be in (0, 600]")
    if protocol == "reaching" and "repetitions" in options:
        r = options["repetitions"]
        if isinstance(r, bool) or not isinstance(r, int) or not 1 <= r <= 20:
            raise AssessmentError(f"repetitions = {r!r} must be an integer in [1, 20]")


def reaching_rng(seed: int) -> np.random.Generator:
    """The reaching protocol's randomness (target order, holds, reaction jitter) for a seed."""
    return np.random.default_rng([int(seed), 17])


def settings_of(rig: Any, options: dict) -> dict:
    """What an assessment ran with: mode, controller, gains, the patient's strength share, the centre posture and
    the protocol's options."""
    from sim.assess import protocols as P

    return {
        "mode": "active",
        "controller": "mfasmc",
        "params": rig.mode.params_dict(),
        "strength_fraction": rig.patient.fraction if rig.patient is not None else None,
        "centre_pose_deg": [math.degrees(v) for v in P.centre_pose(rig)],
        "options": options,
    }


def assessment_spec(
    device: str,
    protocol: str,
    patient: str,
    *,
    seed: int = 0,
    params: dict | None = None,
    sizing: dict | None = None,
    patient_overrides: dict | None = None,
    options: dict | None = None,
) -> dict:
    """The session core's spec of an offline assessment: an assessment session (`sim.assess.live`) as a live one
    is built (`backend.runtime.spec`), the virtual patient `patient` with `patient_overrides`, and what an
    offline run has no use for: no game, no heartbeat watchdog (no client to watch), no safe command held after
    the end (no device to hand over)."""
    from sim.assess.live import transparent_params

    return {
        "device": device,
        "mode": "active",
        "controller": "mfasmc",
        "trajectory": None,
        "params": transparent_params(params),
        "sizing": dict(sizing or {}),
        "virtual_patient": {"profile": patient, **(patient_overrides or {})},
        "safety": {"heartbeat_timeout_s": None},
        "game": {"enabled": False},
        "seed": int(seed),
        "settle_s": 0.0,
        "assessment": {"protocol": protocol, "options": dict(options or {})},
    }


def _check_arguments(
    device: str,
    protocol: str,
    patient: str,
    seed: Any,
    figure: str | Path | None,
    overrides: dict | None,
    options: dict,
) -> None:
    """run_assessment's arguments: AssessmentError naming the bad one."""
    from sim.devices import registered_devices
    from sim.patient import PROFILES

    if protocol not in PROTOCOLS:
        raise AssessmentError(f"protocol = {protocol!r} is not one of {', '.join(PROTOCOLS)}")
    devices = registered_devices()
    if device not in devices:
        raise AssessmentError(f"device = {device!r} is not one of {', '.join(devices)}")
    if patient not in PROFILES:
        raise AssessmentError(f"patient = {patient!r} is not one of {', '.join(PROFILES)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**32:
        raise AssessmentError(f"seed = {seed!r} must be an integer in [0, 2^32)")
    if "profile" in (overrides or {}):
        raise AssessmentError("patient_overrides: the profile is the patient argument, not an override")
    check_options(protocol, options)
    if figure is not None and protocol != "workspace":
        raise AssessmentError(f"figure: only the workspace protocol draws a figure, not {protocol}")


def _assessment_error(exc: SpecError) -> AssessmentError:
    """A SpecError of the session core as an AssessmentError naming run_assessment's argument."""
    msg = exc.message
    if exc.field.startswith("assessment"):  # a protocol option: "assessment.options: distance_m = 0.3: ..."
        return AssessmentError(msg.removeprefix("assessment.options: "))
    arg = {"virtual_patient": "patient_overrides"}.get(exc.field, exc.field)
    if arg == "patient_overrides":
        msg = msg.removeprefix("patient: ")
    return AssessmentError(msg if msg.startswith(arg) else f"{arg}: {msg}")


def run_assessment(
    device: str,
    protocol: str,
    patient: str = "moderate",
    *,
    seed: int = 0,
    figure: str | Path | None = None,
    params: dict | None = None,
    sizing: dict | None = None,
    patient_overrides: dict | None = None,
    **options: Any,
) -> AssessmentResult:
    """Run one protocol offline: an assessment session in the session core (`assessment_spec`), started and
    stepped to its end as fast as it goes. device: a registered device; protocol: rom | workspace | reaching;
    patient: a sim.patient profile; seed: the patient's, the plant's and the protocol's randomness; figure: a PNG
    path (workspace); params: active-mode gains over the transparent defaults (K1 = 0, F_g = 0); sizing: the
    device's sizing (`sim.devices.Sizing` fields); patient_overrides: the virtual patient's keys over its
    profile; options: the protocol's settings (see the module docstring). Raises AssessmentError naming a bad
    argument, and what the protocol's own steps raise."""
    from sim.assess import protocols as P
    from sim.session import SessionCore, SpecError

    _check_arguments(device, protocol, patient, seed, figure, patient_overrides, options)
    seed = int(seed)
    t_wall = time.perf_counter()
    spec = assessment_spec(
        device,
        protocol,
        patient,
        seed=seed,
        params=params,
        sizing=sizing,
        patient_overrides=patient_overrides,
        options=options,
    )
    try:
        core = SessionCore(spec)
    except SpecError as exc:
        raise _assessment_error(exc) from None
    try:
        events = _run_to_end(core, P.longest_s(protocol, options, core.dof))
        simulated_s = float(core.obs.t_s)
    finally:
        core.close()
    a = core.assessment
    if a.exception is not None:
        raise a.exception
    out = a.result or {}
    if out.get("error"):
        raise RuntimeError(out["error"])
    fig_path = None
    if figure is not None and a.data is not None:
        from sim.assess.figure import workspace_figure

        drawn = workspace_figure(figure, a.data, device=device, patient=patient, results=out["results"])
        fig_path = str(drawn)
    return AssessmentResult(
        protocol=protocol,
        device=device,
        patient=patient,
        seed=seed,
        results=out.get("results") or {},
        trials=out.get("trials") or [],
        settings=out.get("settings") or {},
        safety_events=events[:50],
        completed=bool(out.get("completed")),
        simulated_s=simulated_s,
        wall_s=time.perf_counter() - t_wall,
        figure=fig_path,
    )


def _run_to_end(core: Any, longest_s: float) -> list[dict]:
    """Start the assessment session and step it until it is done; returns the supervisor's events ({t_s, kind,
    cause}). Nobody resumes an offline run: a session the supervisor paused (interaction torque over the rating)
    is stopped, and so is one still running after `longest_s` of plant time (a protocol that never ends); the
    protocol then returns what it measured (`completed` False)."""
    cap = int(math.ceil(longest_s / core.dt)) + 1
    core.start()
    while not core.done:
        if core.state == "paused":
            cause = "paused by the supervisor: nobody resumes an offline assessment"
            core.apply({"op": "stop", "cause": cause})
        elif core.steps >= cap and core.state == "running":
            core.apply({"op": "stop", "cause": f"still running after {longest_s:g} s, its longest"})
        core.step()
        if core.chunks:  # the session's sample rows: the protocol keeps the samples it needs itself
            core.take_chunks()
    return [
        {"t_s": e["t_s"], "kind": e["kind"][len("safety.") :], "cause": e["message"]}
        for e in core.take_events()
        if e["kind"].startswith("safety.")
    ]
