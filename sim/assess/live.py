"""A robotic assessment inside the session core (`sim.session.core.SessionCore`): the one driver of its protocol.

A session whose spec has an `assessment` table is an assessment session:

    "assessment": {"protocol": "rom" | "workspace" | "reaching", "options": {...}}

(`options`: the protocol's settings, as `exo assess` takes them: `sim.assess.check_options`). The session core
drives the protocol's steps (`sim.assess.protocols`) through `LiveAssessment`, one control period at a time: a
live assessment session paced to the clock (`backend.runtime`), or an offline one stepped as fast as it goes
(`sim.assess.run_assessment`, `exo assess`). Both build the same spec, so both give the same results:

- the robot is transparent: active mode, controller mfasmc, K1 = 0 and F_g = 0 under the session's own params
  (`transparent_params`); the deviation stop is not armed (no training path);
- the arm starts at the protocol's centre posture (`protocols.centre_pose_for`): a motor arm is placed there; a
  PAM arm, which cannot be placed (its vented muscles hold no pose), starts on its stops and is brought there
  first (`sim.session.placement.Approach`: passive pid along a minimum-jerk path, then held while its muscles fill;
  instruction "start"), the active chain then taking over from the command applied last;
- the patient's goal (`rig.Goal`, or `rig.JointGoal` for ROM) is the mode's reference and, in the simulation,
  the virtual patient's target: the strength-limited patient of `rig.make_assessment_patient`, from the
  session's `virtual_patient` table (`profile` and the patient's keys). Without one (a real patient on the
  device) nobody is simulated; the instructions on screen are what the patient follows;
- each `Run` step is a phase: its samples (t, q, x_ee of the session's own rows, at the control rate) are
  collected while the session runs, the phase's stop rule is asked every `check_every` samples, and at its
  end the phase goes back to the protocol, which sets the next goal at that same step boundary;
- `status()` is the instruction in force for the stream frames (`frame()["assessment"]`): the step (move,
  reach, return, hold, go), which joint and limit, direction or target, the trial, and since when;
- when the protocol returns, `result` holds {"protocol", "results", "trials", "settings", "completed"} and the
  session ends as completed; `data` keeps what else the protocol returned (the workspace protocol's points, for
  its figure: `sim.assess.figure`). A session that ends before (a stop, an e-stop, a guard) ends the protocol
  with what it has measured (`abort`): `completed` False. Steps that raise end the session as faulted
  (`fail`); `exception` keeps what they raised.

While the session is paused the phase collects no samples (the goal's timing is plant time and runs on: a trial
interrupted by a pause is measured as it is). Must not import `backend`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.assess.rig import Approach, AssessmentError, Goal, JointGoal, Phase, make_assessment_patient
from sim.plant import Observation

__all__ = ["ASSESSMENT_KEYS", "LiveAssessment", "check_assessment", "transparent_params"]

ASSESSMENT_KEYS = ("protocol", "options")


def check_assessment(table: Any) -> dict:
    """The spec's `assessment` table checked: AssessmentError naming the key ("assessment.options.max_s")."""
    from sim.assess import PROTOCOLS, check_options

    if not isinstance(table, dict):
        raise AssessmentError(f"assessment must be a table, got {type(table).__name__}")
    unknown = sorted(set(table) - set(ASSESSMENT_KEYS))
    if unknown:
        raise AssessmentError(f"unknown key assessment.{unknown[0]} (valid: {', '.join(ASSESSMENT_KEYS)})")
    protocol = table.get("protocol")
    if protocol not in PROTOCOLS:
        raise AssessmentError(f"assessment.protocol = {protocol!r} is not one of {', '.join(PROTOCOLS)}")
    options = table.get("options") or {}
    if not isinstance(options, dict):
        raise AssessmentError("assessment.options must be a table of the protocol's settings")
    try:
        check_options(protocol, options)
    except AssessmentError as exc:
        raise AssessmentError(f"assessment.options: {exc}") from None
    return {"protocol": protocol, "options": dict(options)}


def transparent_params(params: dict | None) -> dict:
    """The transparent robot of every assessment (K1 = 0, F_g = 0), under the session's own params."""
    out: dict[str, Any] = {"K1": 0.0, "F_g": [0.0, 0.0, 0.0]}
    given = dict(params or {})
    if "support_pct" in given:  # support_pct sets F_g: the two are not given together
        out.pop("F_g")
    out.update(given)
    return out


class LiveAssessment:
    """One protocol's steps driven by the session core; also the "rig" the steps read (`rig.RigLike`)."""

    def __init__(self, table: dict, desc: Any, kin: Any, mode: Any, plant: Any, seed: int, patient_spec):
        from sim.assess import protocols as P
        from sim.assess import reaching_rng

        t = check_assessment(table)
        self.protocol: str = t["protocol"]
        self.options: dict = t["options"]
        self.desc, self.kin, self.mode = desc, kin, mode
        self.dt = float(desc.control_period_s)
        self.seed = int(seed)
        self.joint_space = self.protocol == "rom"
        self.goal: Any = JointGoal(np.zeros(desc.dof)) if self.joint_space else Goal(np.zeros(3))
        #: the mode's reference (the goal itself; a fixed point for joint goals)
        self.ref: Any = Goal(np.zeros(3)) if self.joint_space else self.goal
        self.patient = None
        if patient_spec:
            spec = dict(patient_spec)
            profile = spec.pop("profile", "moderate")
            self.patient = make_assessment_patient(
                profile, desc, getattr(plant, "model", None), self.goal, self.seed, spec, self.joint_space
            )
        self.q0 = P.centre_pose_for(desc)
        #: where the session core resets the plant: the centre posture, or (a PAM arm) its rest on the stops
        self.pam = desc.actuator_kind == "valve_voltage"
        self.start_q0: np.ndarray | None = None if self.pam else self.q0
        if self.protocol == "reaching":
            # every target reachable from the centre posture, checked now (the protocol checks it again from
            # where the hand is when it begins): a refusal naming the option, not a session that faults
            c = np.asarray(kin.fk(self.q0), float)
            d = float(self.options.get("distance_m", 0.10))
            try:
                P._check_reachable(self, [c] + [c + d * np.asarray(u) for u in P.DIRECTIONS_8])
            except AssessmentError as exc:
                raise AssessmentError(f"assessment.options: distance_m = {d:g}: {exc}") from None
        self.approach: Approach | None = None
        self._approach_left = 0
        self._hand_over_due = False
        self._begun = False
        if self.protocol == "rom":
            self._steps = P.rom_steps(self, **self.options)
        elif self.protocol == "workspace":
            self._steps = P.workspace_steps(self, **self.options)
        else:
            self._steps = P.reaching_steps(self, reaching_rng(self.seed), **self.options)
        self._obs: Observation | None = None
        self._ok = True
        self.done = False
        self.result: dict | None = None
        #: what else the protocol returned besides results and trials (workspace: its points, for the figure)
        self.data: Any = None
        #: what the protocol's steps raised, if they did (the session then faults: `fail`)
        self.exception: Exception | None = None
        self.instruction: dict = {"step": "start"}
        self.instruction_t_s = 0.0
        self.phase_index = -1
        self._req: Any = None
        self._k = 0
        self._n = 0
        self._T = self._Q = self._X = np.empty(0)

    # ------------------------------------------------------------------ what the steps read (RigLike)
    @property
    def obs(self) -> Observation:
        if self._obs is None:
            raise RuntimeError("the live assessment has not begun")
        return self._obs

    @property
    def t(self) -> float:
        return float(self.obs.t_s)

    @property
    def ok(self) -> bool:
        return self._ok

    # ------------------------------------------------------------------ driven by the session core
    @property
    def approaching(self) -> bool:
        """A PAM arm is still being brought to the centre posture (`approach_command` drives it)."""
        return self.approach is not None

    def approach_command(self, obs: Observation, dt: float) -> np.ndarray:
        assert self.approach is not None
        return self.approach.command(obs, dt)

    def take_hand_over(self) -> bool:
        """True once, when the approach has ended: the session core hands the arm to the active chain (from the
        command applied last) and calls `begin_protocol`."""
        due, self._hand_over_due = self._hand_over_due, False
        return due

    def begin(self, obs: Observation) -> list[dict]:
        """The session started. A motor arm is at the centre posture and the mode handed over: the protocol
        begins. A PAM arm is first brought there (`approaching`). Returns the instruction events."""
        self._obs = obs
        if self.pam:
            self.approach = Approach(self.desc, np.asarray(obs.q, float), self.q0, float(obs.t_s))
            self._approach_left = self.approach.steps
            self.instruction, self.instruction_t_s = {"step": "start"}, float(obs.t_s)
            return [self._instruction_event()]
        return self.begin_protocol(obs)

    def begin_protocol(self, obs: Observation) -> list[dict]:
        """The arm at the centre posture, the active chain in charge: the goal holds where the hand is and the
        first phase begins. Returns the instruction events."""
        from sim.assess.protocols import Start

        self._obs = obs
        self._begun = True
        try:
            req = next(self._steps)
        except Exception as exc:
            self.exception = exc
            raise
        if not isinstance(req, Start):  # every protocol starts at its centre posture
            raise AssessmentError(f"{self.protocol}: the protocol did not begin at its centre posture")
        if self.joint_space:
            self.goal.q[:] = obs.q
            self.ref.hold(np.asarray(obs.x_ee, float))
        else:
            self.goal.hold(np.asarray(obs.x_ee, float))
        return self._advance(None)

    def on_sample(self, obs: Observation) -> list[dict]:
        """One running control period done (`obs` read after it): kept in the phase; the phase ends by its rule
        or its time limit. Returns the instruction events of a new phase."""
        self._obs = obs
        if self.approach is not None:
            self._approach_left -= 1
            if self._approach_left <= 0:
                self.approach = None
                self._hand_over_due = True
            return []
        if self.done or self._req is None:
            return []
        k = self._k
        self._T[k] = obs.t_s
        self._Q[k] = obs.q
        self._X[k] = obs.x_ee
        k += 1
        self._k = k
        how = None
        if k >= self._n:
            how = "time"
        elif self._req.stop is not None and k % self._req.check_every == 0:
            try:
                stop = self._req.stop(Phase(self._T[:k], self._Q[:k], self._X[:k]), k)
            except Exception as exc:
                self.exception = exc
                raise
            if stop:
                how = "rule"
        if how is None:
            return []
        return self._advance(self._phase(how))

    def abort(self, how: str, obs: Observation | None = None) -> None:
        """The session ended before the protocol did: the phase in progress goes back as it is (stopped by
        `how`), every later one empty, and the protocol returns what it measured (`completed` False)."""
        if self.done:
            return
        if obs is not None:
            self._obs = obs
        self._ok = False
        self.approach = None
        if not self._begun:  # never began: nothing measured
            self.done = True
            self.result = self._package(({}, []), completed=False)
            return
        phase = self._phase(how) if self._req is not None else None
        while not self.done:
            self._advance(phase)
            phase = Phase(np.empty(0), np.empty((0, self.desc.dof)), np.empty((0, 3)), how)

    def fail(self, message: str) -> None:
        """The protocol itself failed (an error in its steps): it ends with nothing measured and the message."""
        self.approach, self._req, self._ok, self.done = None, None, False, True
        self.result = self._package(({}, []), completed=False)
        self.result["error"] = message

    def status(self) -> dict:
        """The instruction in force, for the stream frames."""
        return {
            "protocol": self.protocol,
            "phase": self.phase_index,
            "since_s": round(self.instruction_t_s, 6),
            "done": self.done,
            **_plain(self.instruction),
        }

    # ------------------------------------------------------------------ inside
    def _phase(self, how: str) -> Phase:
        k = self._k
        return Phase(self._T[:k].copy(), self._Q[:k].copy(), self._X[:k].copy(), how)

    def _advance(self, answer: Phase | None) -> list[dict]:
        """Send the protocol the answer to its last step; set up its next phase (or take its result)."""
        from sim.assess.protocols import Run

        try:
            req = self._steps.send(answer)
        except StopIteration as end:
            self._req = None
            self.done = True
            self.result = self._package(end.value, completed=self._ok)
            self.data = end.value[2] if isinstance(end.value, tuple) and len(end.value) > 2 else None
            self.instruction = {"step": "done"}
            self.instruction_t_s = self.t
            return [self._instruction_event()]
        except Exception as exc:
            self.exception = exc
            raise
        if not isinstance(req, Run):
            raise AssessmentError(f"{self.protocol}: a protocol starts once, at its centre posture")
        self._req = req
        self._n = max(1, int(round(req.max_s / self.dt)))
        self._k = 0
        dof = self.desc.dof
        self._T, self._Q, self._X = np.empty(self._n), np.empty((self._n, dof)), np.empty((self._n, 3))
        self.phase_index += 1
        self.instruction = dict(req.instruction)
        self.instruction_t_s = self.t
        if not self._ok:
            return []
        return [self._instruction_event()]

    def _instruction_event(self) -> dict:
        i = self.instruction
        what = (
            i.get("joint")
            or i.get("direction")
            or (f"target {i['target']}" if i.get("target") is not None else "")
        )
        return {
            "kind": "assessment.instruction",
            "message": f"{self.protocol}: {i.get('step')}" + (f" {what}" if what else ""),
            "data": self.status(),
        }

    def _package(self, value: Any, completed: bool) -> dict:
        from sim.assess import settings_of

        results, trials = (value[0], value[1]) if value else ({}, [])
        return _plain(
            {
                "protocol": self.protocol,
                "device": self.desc.device,
                "results": results,
                "trials": trials,
                "settings": settings_of(self, self.options),
                "completed": bool(completed),
            }
        )


def _plain(v: Any) -> Any:
    """JSON-ready: numpy scalars and arrays to numbers and lists, non-finite numbers to None."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v
