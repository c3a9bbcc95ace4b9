"""Virtual patient: the human joint torque tau_h an impaired arm applies to the exoskeleton.

`VirtualPatient(profile, dof, reference, seed, strength=..., ...)` is called by the plant every control
period (`plant.set_patient(p)`):

    tau = patient.torque(t_s, q (dof,) rad, qdot (dof,) rad/s, x_ee (3,) m, jac (3, dof) m/rad) -> (dof,) N m

The plant applies tau to the joints and reports it, with sensor noise, as `Observation.tau_h` (seed 001
eq. 30). The interaction sensors are tared for the limb's weight (the limb's mass rides in the MJCF), so
tau_h is what the patient adds: muscle intent, tremor, pauses, jumps, spastic resistance, passive tissue.

Torque model (every term seeded, deterministic for a given seed and call sequence):

    tau = G(t) * [J^T f_intent] * a(t)  +  tremor  +  jumps  -  spastic(qdot)  -  k_p (q - q_rest) - b_p qdot

- intent: a hand force of `force_n * strength` N. `intent="along"`: along the reference path's tangent at
  the nearest point X0 (back and forth between the path's ends); `"target"`: toward the paced target
  `reference.x_ref(t)` (the flashing ball of seed 001 section 3). For a joint-space reference the intent is a
  joint torque toward q_ref(t), `force_n * strength * 0.3 m` per joint at most.
- G(t): per-joint gains wandering around 1 (`gain_wander`, low-passed noise): the patient cannot
  co-ordinate the joints, so the intent is not exactly along the path (seed 001 Fig. 10's irregular torques).
- a(t): activation in [0, 1]: ramps in over 0.3 s, drops to 0 during pauses (Poisson, `pause_rate_hz`,
  each `pause_s` long on average), decays with fatigue to `fatigue_floor` with time constant `fatigue_s`,
  and is 0 after `stop_after_s` (seed 001 Fig. 10: tau_h stops at 4.5 s).
- tremor: per joint `tremor_nm` * sin(2 pi `tremor_hz` t + phase_j), amplitude slowly modulated.
- jumps: Poisson (`jump_rate_hz`) steps of random sign, up to `jump_nm` per joint, 0.1-0.4 s long.
- spastic: velocity-dependent resistance `spastic_nms` * (|qdot| - `spastic_threshold_rad_s`)_+ sgn(qdot).
- passive tissue: stiffness `passive_k_nm_rad` about the starting posture and damping `passive_b_nms`.

After `stop_after_s` every active term (intent, tremor, jumps) is zero; passive terms stay.
An external hand force (3,) N can be added to the patient's torque or replace it: `set_hand_force(f, replace)`.

Must not import backend, controllers or mujoco.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

__all__ = ["PatientParams", "PROFILES", "VirtualPatient"]

INTENTS = ("along", "target")
_JOINT_LEVER_M = 0.3     # hand force -> joint torque scale for joint-space references


@dataclass(frozen=True)
class PatientParams:
    """Parameters of a virtual patient (units in the names).

    force_n [0, 50] N: nominal intent force at the hand; strength [0, 5]: multiplies it (and tremor, jumps)
    - the therapist's "strength" of the patient record; tremor_nm [0, 5] N m, tremor_hz [0.5, 15] Hz;
    pause_rate_hz [0, 5] 1/s, pause_s [0.01, 10] s; jump_rate_hz [0, 10] 1/s, jump_nm [0, 10] N m;
    gain_wander [0, 1] (std of per-joint gain), fatigue_s (0, inf] s (inf = none), fatigue_floor [0, 1];
    spastic_nms [0, 50] N m s/rad, spastic_threshold_rad_s [0, 10] rad/s; passive_k_nm_rad [0, 50],
    passive_b_nms [0, 10]; stop_after_s (0, inf] s; intent "along" | "target".
    """

    force_n: float = 1.0
    strength: float = 1.0
    tremor_nm: float = 0.0
    tremor_hz: float = 6.0
    pause_rate_hz: float = 0.0
    pause_s: float = 0.3
    jump_rate_hz: float = 0.0
    jump_nm: float = 0.0
    gain_wander: float = 0.0
    fatigue_s: float = math.inf
    fatigue_floor: float = 1.0
    spastic_nms: float = 0.0
    spastic_threshold_rad_s: float = 0.3
    passive_k_nm_rad: float = 0.0
    passive_b_nms: float = 0.0
    stop_after_s: float = math.inf
    intent: str = "along"

    _RANGES = {
        "force_n": (0.0, 50.0), "strength": (0.0, 5.0), "tremor_nm": (0.0, 5.0), "tremor_hz": (0.5, 15.0),
        "pause_rate_hz": (0.0, 5.0), "pause_s": (0.01, 10.0), "jump_rate_hz": (0.0, 10.0),
        "jump_nm": (0.0, 10.0), "gain_wander": (0.0, 1.0), "fatigue_s": (1e-3, math.inf),
        "fatigue_floor": (0.0, 1.0), "spastic_nms": (0.0, 50.0), "spastic_threshold_rad_s": (0.0, 10.0),
        "passive_k_nm_rad": (0.0, 50.0), "passive_b_nms": (0.0, 10.0), "stop_after_s": (1e-3, math.inf),
    }

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "intent":
                if self.intent not in INTENTS:
                    raise ValueError(f"patient.intent = {self.intent!r} is not one of {', '.join(INTENTS)}")
                continue
            v = getattr(self, f.name)
            lo, hi = self._RANGES[f.name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or not (lo <= v <= hi):
                raise ValueError(f"patient.{f.name} = {v!r} is outside [{lo}, {hi}]")


# Profiles. Forces are hand-force equivalents; with seed 001's admittance (K2 = 2 N s/m) a 1 N intent moves
# the hand at roughly 0.1-0.25 m/s, so these are the gentle efforts of a weak arm.
PROFILES: dict[str, PatientParams] = {
    # a limp arm carried by the robot: only tissue stiffness and damping
    "passive": PatientParams(force_n=0.0, passive_k_nm_rad=0.3, passive_b_nms=0.05),
    # seed 001 Fig. 10: irregular torques with tremor, pauses and jumps, stopping at 4.5 s
    "seed_fig10": PatientParams(force_n=0.6, tremor_nm=0.04, tremor_hz=6.0, pause_rate_hz=0.5, pause_s=0.3,
                                jump_rate_hz=0.8, jump_nm=0.12, gain_wander=0.35, stop_after_s=4.5),
    # a moderately impaired arm: steadier, tires over a session
    "moderate": PatientParams(force_n=1.0, tremor_nm=0.02, tremor_hz=5.0, pause_rate_hz=0.1, pause_s=0.5,
                              jump_rate_hz=0.1, jump_nm=0.05, gain_wander=0.15, fatigue_s=900.0,
                              fatigue_floor=0.6, passive_k_nm_rad=0.1, passive_b_nms=0.02),
    # weak with a strong tremor
    "weak_tremor": PatientParams(force_n=0.4, tremor_nm=0.15, tremor_hz=5.0, pause_rate_hz=0.3, pause_s=0.4,
                                 gain_wander=0.25, passive_k_nm_rad=0.1, passive_b_nms=0.02),
    # spasticity: resistance that grows with joint speed beyond a threshold
    "spastic": PatientParams(force_n=0.8, tremor_nm=0.03, tremor_hz=6.0, gain_wander=0.2, spastic_nms=3.0,
                             spastic_threshold_rad_s=0.2, passive_k_nm_rad=0.5, passive_b_nms=0.1),
}


class VirtualPatient:
    """A seeded virtual patient (see the module docstring for the torque model).

    profile: one of `PROFILES`; dof: number of joints; reference: a `sim.trajectories` Trajectory (Cartesian
    paths give the "along"/"target" intent, joint kinds a joint-space intent) or None (no intent);
    seed: RNG seed; keyword overrides: any `PatientParams` field (`strength`, `tremor_nm`, `stop_after_s`, ...).
    """

    def __init__(self, profile: str = "moderate", dof: int = 5, reference: Any = None, seed: int = 0,
                 **overrides: Any):
        if profile not in PROFILES:
            raise ValueError(f"patient.profile = {profile!r} is not one of {', '.join(PROFILES)}")
        if not isinstance(dof, int) or isinstance(dof, bool) or not 1 <= dof <= 12:
            raise ValueError(f"dof = {dof!r} is outside 1..12")
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
            raise ValueError(f"seed must be an integer, got {seed!r}")
        names = {f.name for f in fields(PatientParams)}
        for k in overrides:
            if k not in names:
                raise ValueError(f"unknown patient key {k!r} (valid: {', '.join(sorted(names))})")
        self.profile = profile
        self.params = replace(PROFILES[profile], **overrides)
        self.dof = dof
        self.reference = reference
        self.seed = int(seed)
        self._cartesian = bool(getattr(reference, "cartesian", False))
        self._x0 = np.zeros(3)
        self._tan = np.zeros(3)
        self._f = np.zeros(3)
        self._tau = np.zeros(dof)
        self._f_ext = np.zeros(3)
        self._f_ext_on = False
        self._replace = False
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Restart the patient's random processes from its seed (the same run again)."""
        p = self.params
        self._rng = np.random.default_rng(self.seed)
        rng = self._rng
        self._phase = rng.uniform(0, 2 * math.pi, self.dof)
        self._trem_mod_phase = rng.uniform(0, 2 * math.pi, self.dof)
        self._gain = np.ones(self.dof)
        self._gain_state = np.zeros(self.dof)
        self._t_prev: float | None = None
        self._act = 0.0
        self._direction = 1.0
        self._q_rest: np.ndarray | None = None
        self._pause_until = -1.0
        self._next_pause = self._draw(p.pause_rate_hz, 0.0)
        self._jump = np.zeros(self.dof)
        self._jump_until = -1.0
        self._next_jump = self._draw(p.jump_rate_hz, 0.0)

    def _draw(self, rate: float, t: float) -> float:
        return math.inf if rate <= 0 else t + float(self._rng.exponential(1.0 / rate))

    def set_hand_force(self, f_world_n: np.ndarray | None, replace: bool = False) -> None:
        """An external hand force (3,) N (e.g. dragged in the 3D view) added to the patient's torque as J^T f,
        or replacing it (`replace=True`); None removes it."""
        if f_world_n is None:
            self._f_ext[:] = 0.0
            self._f_ext_on = False
            self._replace = False
            return
        f = np.asarray(f_world_n, float).reshape(-1)
        if f.shape != (3,) or not np.all(np.isfinite(f)) or np.abs(f).max() > 200.0:
            raise ValueError(f"hand force must be a finite (3,) vector within 200 N per axis, got {f_world_n!r}")
        self._f_ext[:] = f
        self._f_ext_on = True
        self._replace = bool(replace)

    # ------------------------------------------------------------------ the torque
    def activation(self, t_s: float) -> float:
        """Current activation a(t) in [0, 1] (after the last `torque` call)."""
        return self._act

    def torque(self, t_s: float, q: np.ndarray, qdot: np.ndarray, x_ee: np.ndarray, jac: np.ndarray) -> np.ndarray:
        """Human joint torque (dof,) N m at time t_s (see module docstring). Returns a fresh array."""
        p = self.params
        t = float(t_s)
        dt = 0.001 if self._t_prev is None else min(max(t - self._t_prev, 0.0), 0.1)
        self._t_prev = t
        if self._q_rest is None:
            self._q_rest = np.array(q, float)
        tau = self._tau
        tau[:] = 0.0
        if not (self._f_ext_on and self._replace):
            active = t < p.stop_after_s
            self._update_events(t, dt, active)
            if active and p.strength > 0:
                self._intent_torque(t, q, x_ee, jac, tau)
                if p.tremor_nm > 0:
                    mod = 0.75 + 0.25 * np.sin(2 * math.pi * 0.3 * t + self._trem_mod_phase)
                    tau += p.strength * p.tremor_nm * mod * np.sin(2 * math.pi * p.tremor_hz * t + self._phase)
                if t < self._jump_until:
                    tau += p.strength * self._jump
            # passive terms act whatever the patient intends
            if p.spastic_nms > 0:
                excess = np.maximum(np.abs(qdot) - p.spastic_threshold_rad_s, 0.0)
                tau -= p.spastic_nms * excess * np.sign(qdot)
            if p.passive_k_nm_rad > 0 or p.passive_b_nms > 0:
                tau -= p.passive_k_nm_rad * (q - self._q_rest) + p.passive_b_nms * qdot
        if self._f_ext_on:
            tau += jac.T @ self._f_ext
        return tau.copy()

    def _update_events(self, t: float, dt: float, active: bool) -> None:
        p = self.params
        rng = self._rng
        # pauses (Poisson starts, exponential lengths with mean pause_s)
        if t >= self._next_pause:
            self._pause_until = t + float(rng.exponential(p.pause_s))
            self._next_pause = self._draw(p.pause_rate_hz, self._pause_until)
        # jumps: a sudden torque step on every joint, random sign and size
        if t >= self._next_jump:
            self._jump = p.jump_nm * rng.uniform(-1.0, 1.0, self.dof)
            self._jump_until = t + float(rng.uniform(0.1, 0.4))
            self._next_jump = self._draw(p.jump_rate_hz, self._jump_until)
        # per-joint gain wander: first-order filtered white noise, time constant 0.5 s, std gain_wander
        if p.gain_wander > 0:
            a = dt / 0.5
            self._gain_state += -a * self._gain_state + math.sqrt(2 * a) * rng.standard_normal(self.dof)
            self._gain = np.maximum(1.0 + p.gain_wander * self._gain_state, 0.0)
        # activation: ramp-in, pauses, fatigue, stop; first-order smoothing with 60 ms
        target = 0.0
        if active and t >= self._pause_until:
            target = min(1.0, t / 0.3)
            if math.isfinite(p.fatigue_s):
                target *= p.fatigue_floor + (1.0 - p.fatigue_floor) * math.exp(-t / p.fatigue_s)
        if not active:
            self._act = 0.0
        else:
            self._act += (target - self._act) * min(1.0, dt / 0.06)

    def _intent_torque(self, t: float, q: np.ndarray, x_ee: np.ndarray, jac: np.ndarray, tau: np.ndarray) -> None:
        p = self.params
        ref = self.reference
        if ref is None or self._act <= 0.0:
            return
        mag = p.force_n * p.strength * self._act
        if self._cartesian:
            f = self._f
            if p.intent == "along":
                s = ref.nearest_into(np.asarray(x_ee, float), self._x0, self._tan)
                L = ref.length_m
                if getattr(ref, "closed", False):
                    self._direction = 1.0
                elif self._direction > 0 and s >= L - 0.005:
                    self._direction = -1.0
                elif self._direction < 0 and s <= 0.005:
                    self._direction = 1.0
                f[:] = self._tan * (mag * self._direction)
            else:
                d = np.asarray(ref.x_ref(t), float) - x_ee
                n = float(np.linalg.norm(d))
                # full effort beyond 2 cm from the target, proportional inside
                f[:] = d * (mag / max(n, 0.02))
            tau += self._gain * (jac.T @ f)
        else:
            e = np.asarray(ref.q_ref(t), float) - q
            tau += self._gain * (mag * _JOINT_LEVER_M) * np.tanh(e / 0.1)
