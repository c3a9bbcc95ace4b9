"""What an assessment's protocol steps run on: the patient's goals, the phases' samples, the strength-limited
virtual patient, and the approach that brings a PAM arm to the start pose.

There is no loop here: the session core (`sim.session.core.SessionCore`) steps the plant, the transparent
active mode and the safety supervisor of an assessment session (spec `assessment`, `sim.assess.live`), as of
any session, for the live runtime and for `sim.assess.run_assessment` alike. Each phase of a protocol gives the
patient a goal (`Goal`: a Cartesian point reached at the patient's pace, or `JointGoal`: a joint pose), which is
also the mode's reference; its samples (t, q, x_ee at the control rate) go back to the protocol as a `Phase`.
`RigLike` is what the protocols' steps read of their driver (`sim.assess.live.LiveAssessment`).

The robot is transparent: active mode (seed 001's admittance + MFASMC chain) with no compensation force
(F_g = 0), no guidance (K1 = 0 unless asked) and the mode's K2. The deviation stop is not armed: an
assessment has no training path to leave (the patient is asked to go as far as they can); every other
guard of the supervisor acts as in a session (range, speed, saturation, interaction torque, NaN).

`StrengthLimitedPatient` wraps `sim.patient.VirtualPatient`. The simulated interaction sensors are tared for
the limb's weight, which the robot's velocity loop carries; with F_g = 0 a real patient has to hold their
arm up themselves, and this is what limits a weak patient's reach. Per joint j the patient's muscles give
at most cap_j = strength_fraction * MVC_j (the patient's share of a healthy adult's isometric strength
`HEALTHY_MVC_NM`, our rounded estimates that only set the scale), and what the robot feels is

    tau_h_j = clip(h_j(q) + tau_vp_j, -cap_j, cap_j) - h_j(q)

h(q) the torque that holds the patient's limb segments (the MJCF bodies `patient_*`) against gravity,
tau_vp the virtual patient's torque (intent, tremor, pauses, tissue). Below the limit this is tau_vp; near
it the intent fades; beyond it the unsupported weight pulls the arm back down: the reach ends where h_j =
cap_j, lowest for the shoulder (Beer, Dewald and colleagues' loss of reaching workspace with shoulder
loading after stroke: Sukal, Ellis & Dewald 2007, Exp Brain Res 183:215). strength_fraction =
0.05 + 0.15 * force_n * strength of the profile (moderate 0.20, weak_tremor 0.11; our choice).

Must not import `backend`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np

from sim.plant import Observation
from sim.session.placement import Approach

__all__ = [
    "AssessmentError",
    "Goal",
    "JointGoal",
    "StrengthLimitedPatient",
    "Approach",
    "Phase",
    "HEALTHY_MVC_NM",
    "RigLike",
    "make_assessment_patient",
    "strength_fraction",
]

G = 9.81

# Healthy-adult isometric joint strength, N m: our rounded estimates (adult men and women mixed), used only as
# the scale of a virtual patient's strength; they are no norms.
HEALTHY_MVC_NM = {
    "shoulder_abduction": 40.0,
    "shoulder_flexion": 45.0,
    "elbow_flexion": 50.0,
    "wrist_pronation": 7.0,
    "wrist_flexion": 10.0,
}
_DEFAULT_MVC_NM = 20.0


class AssessmentError(ValueError):
    """An assessment that cannot run; the message names the argument and what is valid."""


def strength_fraction(force_n: float, strength: float) -> float:
    """A virtual patient's share of healthy isometric strength from its profile's intent force (our mapping)."""
    return float(min(1.0, max(0.0, 0.05 + 0.15 * force_n * strength)))


class Goal:
    """Where the patient is trying to get, for `intent="target"`: from `a` to `b` (3,) m along a minimum-jerk
    profile of `duration_s` starting at `t0_s` (the patient's pace), then `b`. Also the mode's reference: the
    segment a-b (`nearest_into`), which with K1 = 0 only names X0 in the telemetry."""

    cartesian = True
    closed = False
    length_m = 1.0  # read by VirtualPatient for "along" intents only

    def __init__(self, x: np.ndarray):
        self.a = np.asarray(x, float).copy()
        self.b = self.a.copy()
        self.t0 = 0.0
        self.T = 1.0
        self._out = np.zeros(3)

    def move(self, a: np.ndarray, b: np.ndarray, t0_s: float, duration_s: float) -> None:
        self.a = np.asarray(a, float).copy()
        self.b = np.asarray(b, float).copy()
        self.t0 = float(t0_s)
        self.T = max(float(duration_s), 1e-3)

    def hold(self, x: np.ndarray) -> None:
        self.move(x, x, 0.0, 1.0)

    def x_ref(self, t_s: float) -> np.ndarray:
        u = min(max((t_s - self.t0) / self.T, 0.0), 1.0)
        s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
        return self.a + (self.b - self.a) * s

    def nearest_into(self, x: np.ndarray, x0_out: np.ndarray, tangent_out: np.ndarray) -> float:
        d = self.b - self.a
        L = float(np.linalg.norm(d))
        if L < 1e-9:
            x0_out[:] = self.a
            tangent_out[:] = 0.0
            return 0.0
        tangent_out[:] = d / L
        s = min(max(float((x - self.a) @ tangent_out), 0.0), L)
        x0_out[:] = self.a + tangent_out * s
        return s


class JointGoal:
    """A joint pose (dof,) rad the patient moves toward (VirtualPatient's joint-space intent)."""

    cartesian = False

    def __init__(self, q: np.ndarray):
        self.q = np.asarray(q, float).copy()

    def q_ref(self, t_s: float) -> np.ndarray:
        return self.q.copy()

    def qdot_ref(self, t_s: float) -> np.ndarray:
        return np.zeros_like(self.q)


class StrengthLimitedPatient:
    """A `VirtualPatient` that must hold its own arm against gravity with limited strength (module docstring).

    vp: the VirtualPatient; model: the plant's MuJoCo model (its `patient_*` bodies are the limb); joint_names;
    fraction: share of `HEALTHY_MVC_NM`.
    """

    def __init__(self, vp: Any, model: Any, joint_names: tuple[str, ...], fraction: float):
        self.vp = vp
        self.dof = len(joint_names)
        self.fraction = float(fraction)
        mvc = np.array([HEALTHY_MVC_NM.get(n, _DEFAULT_MVC_NM) for n in joint_names])
        self.cap_nm = self.fraction * mvc
        self._m = model
        self._d = mujoco.MjData(model)
        self._bodies = [
            i
            for i in range(model.nbody)
            if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) or "").startswith("patient_")
        ]
        self._w = np.array([float(model.body_mass[b]) * G for b in self._bodies])
        self._jac = np.zeros((3, model.nv))
        self._h = np.zeros(self.dof)
        self._out = np.zeros(self.dof)

    def holding_torque(self, q: np.ndarray) -> np.ndarray:
        """(dof,) N m the muscles need to hold the limb still at q (against gravity)."""
        d = self._d
        d.qpos[: self.dof] = q
        mujoco.mj_kinematics(self._m, d)
        mujoco.mj_comPos(self._m, d)
        h = self._h
        h[:] = 0.0
        for b, w in zip(self._bodies, self._w, strict=True):
            mujoco.mj_jacBodyCom(self._m, d, self._jac, None, b)
            h += w * self._jac[2, : self.dof]
        return h

    def utilisation(self, q: np.ndarray) -> np.ndarray:
        """|h_j(q)| / cap_j: 1 where holding the arm takes all of joint j's strength."""
        return np.abs(self.holding_torque(q)) / np.maximum(self.cap_nm, 1e-9)

    def torque(
        self, t_s: float, q: np.ndarray, qdot: np.ndarray, x_ee: np.ndarray, jac: np.ndarray
    ) -> np.ndarray:
        tau = self.vp.torque_view(t_s, q, qdot, x_ee, jac)
        h = self.holding_torque(q)
        np.clip(h + tau, -self.cap_nm, self.cap_nm, out=self._out)
        self._out -= h
        return self._out.copy()


# A PAM arm cannot be placed at a pose: its vented muscles do not hold one (placed at the centre posture it falls,
# the elbow past the 4.5 rad/s overspeed trip within 0.3 s), so it starts on its stops and is brought there the
# way a therapist would (`Approach`: passive pid along a minimum-jerk path of APPROACH_S, then SETTLE_S held while
# the muscles fill); the session core steps it before the protocol begins, then hands the arm to the active
# chain from the command applied last (`sim.assess.live`). Not part of the measurement. One source with the
# session's own placement (`sim.session.placement`).


@dataclass
class Phase:
    """Samples of one phase at the control rate: t (N,) s, q (N, dof) rad, x (N, 3) m."""

    t: np.ndarray
    q: np.ndarray
    x: np.ndarray
    stopped_by: str = "time"  # "rule" | "time" | "safety" | "plant_error"


class RigLike(Protocol):
    """What the protocols' steps read of whoever runs them: `sim.assess.live.LiveAssessment`, which the session
    core drives (a test may hand the steps a stand-in)."""

    desc: Any
    dt: float
    goal: Any
    kin: Any
    mode: Any
    patient: Any  # StrengthLimitedPatient, or None (a real patient: no strength model)

    @property
    def obs(self) -> Observation: ...

    @property
    def t(self) -> float: ...

    @property
    def ok(self) -> bool: ...


def make_assessment_patient(
    profile: str,
    desc: Any,
    model: Any,
    goal: Any,
    seed: int,
    overrides: dict | None = None,
    joint_space: bool = False,
) -> StrengthLimitedPatient:
    """The virtual patient of an assessment: `sim.patient.VirtualPatient` of `profile` aiming at `goal` (a point,
    `intent="target"`; a joint pose for ROM), holding its own arm with its profile's strength. AssessmentError
    naming the patient's bad key."""
    from sim.patient import PROFILES, VirtualPatient

    if profile not in PROFILES:
        raise AssessmentError(f"patient = {profile!r} is not one of {', '.join(PROFILES)}")
    try:
        vp = VirtualPatient(
            profile,
            dof=desc.dof,
            reference=goal,
            seed=seed,
            **dict(overrides or {}, **({} if joint_space else {"intent": "target"})),
        )
    except (TypeError, ValueError) as exc:
        raise AssessmentError(f"patient: {exc}") from None
    return StrengthLimitedPatient(
        vp, model, desc.joint_names, strength_fraction(vp.params.force_n, vp.params.strength)
    )


def fk_grid(
    kin: Any,
    q_min: np.ndarray,
    q_max: np.ndarray,
    per_joint: int | None = None,
    max_points: int = 20000,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Hand points (N, 3) m of the device over its joint ranges: a grid of `per_joint` values per joint (by
    default as fine as max_points allows, at least 9; random poses instead when that grid would exceed
    max_points). A fine grid matters for a thin slice of it (the horizontal band of the workspace figure): a
    3-joint arm at 9 values per joint leaves a 4 cm band too sparse for its hull."""
    dof = len(q_min)
    if per_joint is None:
        per_joint = max(9, int(max_points ** (1.0 / dof) + 1e-9))
    if per_joint**dof <= max_points:
        axes = [np.linspace(q_min[j], q_max[j], per_joint) for j in range(dof)]
        Qs = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dof)
    else:
        rng = rng or np.random.default_rng(0)
        Qs = q_min + rng.random((max_points, dof)) * (q_max - q_min)
    return np.array([kin.fk(q) for q in Qs], float)


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> float | None:
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na < 1e-9 or nb < 1e-9:
        return None
    c = float(np.clip(a @ b / (na * nb), -1.0, 1.0))
    return math.degrees(math.acos(c))
