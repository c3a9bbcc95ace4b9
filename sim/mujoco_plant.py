"""`MujocoPlant`: the `sim.plant.Plant` protocol over a MuJoCo model, an actuation hook and a description.

Generic over devices: `sim.devices.make_plant(name, ...)` builds one from a registered builder's
`(mujoco.MjModel, actuation, PlantDescription)`. One control period of `step()`:

1. the actuation hook turns the applied command into joint torques:
   `actuation.torque(u: (dof,), q: (dof,) rad, qdot: (dof,) rad/s, dt: s) -> (dof,) N m`
   (the hook also has `kind`, `u_min`, `u_max`, `reset()`, `state() -> (dof,)`, `safe_command() -> (dof,)`);
2. the virtual patient, when set, adds its joint torque `patient.torque(t_s, q, qdot, x_ee, jac)` (read-only
   views valid during the call: a patient that keeps one copies it), and the external hand force set by `set_hand_force(f_world_n)` adds J^T f at the `hand` site;
3. the sum goes into `data.qfrc_applied` and the physics advances by the control period (as many
   `model.opt.timestep` substeps as it takes, the torque held).

Kinematic quantities are kept consistent with the state after every step (`mj_step2` then `mj_step1`),
so `read().x_ee` is the hand of `read().q`. `Observation.tau_h` is the interaction torque as the seed-001
force sensors measure it (eq. 30: tau_h_i = F_P_i * L_i): the true patient + hand-force torque plus the
sensor's Gaussian force noise `tau_h_noise_n` (N) times its lever `sensor_lever_m` (m), seeded. `reset()`
re-seeds it, so a reset plant replays the same run for the same commands.

Divergence (non-finite state, |qacc| above `qacc_max`, |qvel| above `qvel_max`) or any increase of MuJoCo's
warning counters raises `PlantError`; the plant then refuses to step until `reset()`.

Beyond the protocol (simulation only): `set_patient(p)`, `set_hand_force(f (3,) N)` (through the cuffs:
measured in tau_h), `set_joint_torque(tau (dof,) N m)` (a bump on the frame: not measured), `jacobian()`
(3, dof), `actuator_torque()` and `true_tau_h()` of the last step, `actuation` (the hook), `model`/`data`
(for viewers: read, do not write), `time_s`.

Speed: views into MjData are taken once; the per-step checks and saturation run in compiled kernels; the
Jacobian is computed only when a patient or a hand force needs it. Must not import `backend`, nor
`controllers` beyond its jit helper (`controllers._jit`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from controllers._jit import jit
from sim.plant import Observation, PlantDescription, PlantError

_obs = Observation.make

__all__ = ["MujocoPlant"]

_NOISE_BLOCK = 4096


@jit
def _saturate(c, lo, hi, safe, out):  # pragma: no cover - compiled
    """out = c clipped to [lo, hi], a non-finite entry replaced by safe; False if there was one."""
    ok = True
    for i in range(out.shape[0]):
        v = c[i]
        if not math.isfinite(v):
            v = safe[i]
            ok = False
        if v < lo[i]:
            v = lo[i]
        elif v > hi[i]:
            v = hi[i]
        out[i] = v
    return ok


@jit
def _check(qpos, qvel, qacc, warn, qacc_max, qvel_max, warn_count):  # pragma: no cover - compiled
    """0 ok, 1 non-finite state, 2 huge acceleration or speed, 3 a new MuJoCo warning."""
    code = 0
    for i in range(qpos.shape[0]):
        if not (math.isfinite(qpos[i])):
            code = 1
    for i in range(qvel.shape[0]):
        if not (math.isfinite(qvel[i])):
            code = 1
        elif abs(qvel[i]) > qvel_max and code == 0:
            code = 2
        a = qacc[i]
        if not math.isfinite(a):
            code = 1
        elif abs(a) > qacc_max and code == 0:
            code = 2
    if code:
        return code
    n = 0
    for i in range(warn.shape[0]):
        n += warn[i]
    return 3 if n != warn_count else 0


@jit
def _external(tau_p, jac, f, has_force, ext):  # pragma: no cover - compiled
    """ext = patient torque + J^T f (when has_force); False if the patient's torque is not finite."""
    ok = True
    for i in range(ext.shape[0]):
        v = tau_p[i]
        if not math.isfinite(v):
            ok = False
            v = 0.0
        if has_force:
            v += jac[0, i] * f[0] + jac[1, i] * f[1] + jac[2, i] * f[2]
        ext[i] = v
    return ok


@jit
def _apply(tau_act, tau_ext, tau_dist, noise, k, qfrc, tau_h):  # pragma: no cover - compiled
    """qfrc = actuator + interaction + disturbance torque; tau_h = interaction torque + sensor noise row k."""
    for i in range(qfrc.shape[0]):
        qfrc[i] = tau_act[i] + tau_ext[i] + tau_dist[i]
        tau_h[i] = tau_ext[i] + noise[k, i]


class MujocoPlant:
    """A simulated exoskeleton behind the `Plant` protocol.

    `model`: compiled MjModel with one hinge per device joint (nq == nv == dof) and a site named
    `desc.extra["hand_site"]` (default "hand"). `actuation`: the device's actuation hook. `seed`: sensor
    noise seed. `tau_h_noise_n`: std of the interaction-force sensors' noise, N. `sensor_lever_m`: distance of
    each force sensor from its joint axis, (dof,) m or one number. `qacc_max` (rad/s^2), `qvel_max` (rad/s):
    divergence thresholds.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        actuation,
        desc: PlantDescription,
        *,
        seed: int = 0,
        tau_h_noise_n: float = 0.3,
        sensor_lever_m: float | list | np.ndarray = 0.1,
        qacc_max: float = 1e5,
        qvel_max: float = 1e3,
    ):
        dof = desc.dof
        if model.nq != dof or model.nv != dof:
            raise ValueError(f"model has nq={model.nq}, nv={model.nv}; the description has {dof} joints")
        if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)):
            raise ValueError(f"seed must be an integer, got {seed!r}")
        if not (0.0 <= float(tau_h_noise_n) <= 100.0):
            raise ValueError(f"tau_h_noise_n must be in [0, 100] N, got {tau_h_noise_n}")
        lever = np.broadcast_to(np.asarray(sensor_lever_m, dtype=float), (dof,)).copy()
        if not np.all((lever > 0.0) & (lever <= 1.0)):
            raise ValueError(f"sensor_lever_m must be in (0, 1] m per joint, got {sensor_lever_m}")
        self.model = model
        self.data = mujoco.MjData(model)
        self._act = actuation
        self._desc = desc
        self._dof = dof
        self._seed = int(seed)
        self._noise_std = float(tau_h_noise_n)
        self._lever = lever
        self._qacc_max = float(qacc_max)
        self._qvel_max = float(qvel_max)
        dt = float(desc.control_period_s)
        self._dt = dt
        self._nsub = max(1, int(round(dt / float(model.opt.timestep))))
        if abs(self._nsub * model.opt.timestep - dt) > 1e-9:
            raise ValueError(
                f"control period {dt} s is not a multiple of the physics timestep {model.opt.timestep} s"
            )
        site = desc.extra.get("hand_site", "hand")
        self._sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self._sid < 0:
            raise ValueError(f"model has no site {site!r} for the end point")
        d = self.data
        # views into MjData, taken once (valid for the lifetime of `data`)
        self._qpos = d.qpos
        self._qvel = d.qvel
        self._qacc = d.qacc
        self._qfrc = d.qfrc_applied
        self._warn = d.warning.number
        self._site = d.site_xpos[self._sid]
        # read-only views handed to the patient (valid during the call; a patient that keeps one copies it)
        self._ro = []
        for arr in (self._qpos, self._qvel, self._site):
            v = arr.view()
            v.flags.writeable = False
            self._ro.append(v)
        self._u_lo = np.asarray(desc.u_min, dtype=float).copy()
        self._u_hi = np.asarray(desc.u_max, dtype=float).copy()
        self._safe = np.asarray(actuation.safe_command(), dtype=float).copy()
        self._u = self._safe.copy()
        self._cmd_buf = np.zeros(dof)
        self._tau_ext = np.zeros(dof)  # patient + hand force, N m
        self._zeros = np.zeros(dof)
        self._tau_dist = np.zeros(dof)  # joint disturbance torque (not seen by the interaction sensors)
        self._tau_h = np.zeros(dof)  # measured interaction torque, N m
        self._tau_total = np.zeros(dof)
        self._jac = np.zeros((3, model.nv))
        self._jac_ro = self._jac.view()
        self._jac_ro.flags.writeable = False
        self._f_hand = np.zeros(3)
        self._has_force = False
        self._patient = None
        self._ptorque = None
        self._broken: str | None = None
        self._warn_count = 0
        self._steps = 0
        # PAM devices: one compiled call for the actuation and the torque sum
        fused = getattr(actuation, "fused_args", None)
        self._fused: Callable[..., Any] | None
        self._fused_lead: tuple[Any, ...]
        self._fused, self._fused_lead = fused() if callable(fused) else (None, ())
        # motor devices: the hook's torque and the sum in one compiled call
        self._torque_apply = getattr(actuation, "torque_apply", None) if self._fused is None else None
        self._rng = np.random.default_rng(self._seed)
        self._noise = np.zeros((_NOISE_BLOCK, dof))
        self._noise_i = 0
        self._q0 = model.key_qpos[0].copy() if model.nkey else np.zeros(dof)
        self.reset()

    # ------------------------------------------------------------------ protocol
    def describe(self) -> PlantDescription:
        return self._desc

    def reset(self, q0: np.ndarray | None = None) -> Observation:
        """Put the arm at rest at q0 ((dof,) rad, default the `home` keyframe), vent/zero the actuators."""
        if q0 is None:
            q = self._q0.copy()
        else:
            q = np.asarray(q0, dtype=float).reshape(-1)
            if q.shape != (self._dof,):
                raise ValueError(f"q0 must have shape ({self._dof},), got {q.shape}")
            lo, hi = self._desc.q_min, self._desc.q_max
            for i, name in enumerate(self._desc.joint_names):
                if not (math.isfinite(q[i]) and lo[i] - 1e-9 <= q[i] <= hi[i] + 1e-9):
                    raise ValueError(f"q0[{i}] ({name}) = {q[i]} rad is outside [{lo[i]}, {hi[i]}] rad")
        mujoco.mj_resetData(self.model, self.data)
        self._qpos[:] = q
        self._qvel[:] = 0.0
        self._act.reset()
        # the same run again: the attached patient restarts from its seed, and no hand force is left on
        if self._patient is not None and callable(getattr(self._patient, "reset", None)):
            self._patient.reset()
        self._f_hand[:] = 0.0
        self._has_force = False
        self._u[:] = self._safe
        self._tau_ext[:] = 0.0
        self._tau_dist[:] = 0.0
        self._tau_h[:] = 0.0
        self._qfrc[:] = 0.0
        self._rng = np.random.default_rng(self._seed)
        self._noise_i = _NOISE_BLOCK
        self._broken = None
        self._steps = 0
        mujoco.mj_forward(self.model, self.data)
        self._warn_count = int(self._warn.sum())
        return self.read()

    def read(self) -> Observation:
        return _obs(
            float(self.data.time),
            self._qpos.copy(),
            self._qvel.copy(),
            self._act.state(),
            self._tau_h.copy(),
            self._site.copy(),
            0 if self._broken is None else 1,
        )

    def write(self, command: np.ndarray) -> np.ndarray:
        """Saturate `command` ((dof,) V or N m) to [u_min, u_max]; non-finite entries become the safe value
        (and the actuation enters its safe state: a motor drive brakes, see `safe_state`)."""
        c = (
            command
            if isinstance(command, np.ndarray) and command.dtype == np.float64
            else np.asarray(command, dtype=float)
        )
        if c.shape != (self._dof,):
            raise ValueError(f"command must have shape ({self._dof},), got {c.shape}")
        if not _saturate(c, self._u_lo, self._u_hi, self._safe, self._u):
            self._act.safe_command()
        return self._u.copy()

    def step(self) -> None:
        if self._broken is not None:
            raise PlantError(f"plant stopped after: {self._broken}; reset() first")
        fast = self._fused is not None or self._torque_apply is not None
        ext = 0
        tp = self._zeros
        if self._patient is not None or self._has_force:
            if not fast:
                self._external_torque()
            else:  # the interaction torque is summed inside the actuation's compiled call
                tp = self._patient_torque()
                ext = 2 if self._has_force else 1
        if self._noise_i >= _NOISE_BLOCK:
            self._refill_noise()
        k = self._noise_i
        self._noise_i = k + 1
        if self._fused is not None:
            act = self._act
            ok = self._fused(
                *self._fused_lead,
                self._u,
                self._qpos,
                self._qvel,
                self._dt,
                act._fscale,
                act._hscale,
                act._tau,
                tp,
                self._jac,
                self._f_hand,
                ext,
                self._tau_ext,
                self._tau_dist,
                self._noise,
                k,
                self._qfrc,
                self._tau_h,
            )
        elif self._torque_apply is not None:
            ok = self._torque_apply(
                self._u,
                self._qvel,
                tp,
                self._jac,
                self._f_hand,
                ext,
                self._tau_ext,
                self._tau_dist,
                self._noise,
                k,
                self._qfrc,
                self._tau_h,
            )
        else:
            ok = True
            tau = self._act.torque(self._u, self._qpos, self._qvel, self._dt)
            _apply(tau, self._tau_ext, self._tau_dist, self._noise, k, self._qfrc, self._tau_h)
        if not ok:
            # the actuation already advanced this period: the plant cannot carry on a step ahead of its physics
            self._broken = "a non-finite patient torque"
            raise PlantError(f"patient torque must be finite, got {tp!r}")
        m, d = self.model, self.data
        if self._nsub == 1:
            mujoco.mj_step2(m, d)
            mujoco.mj_step1(m, d)
        else:
            for _ in range(self._nsub):
                mujoco.mj_step2(m, d)
                mujoco.mj_step1(m, d)
        self._steps += 1
        code = _check(
            self._qpos, self._qvel, self._qacc, self._warn, self._qacc_max, self._qvel_max, self._warn_count
        )
        if code:
            self._fail(code, int(self._warn.sum()))

    def safe_state(self) -> np.ndarray:
        """The actuation's safe command, (dof,): vented valves, or zero motor torque, which also arms the
        drives' dynamic braking until the next non-zero command (`MotorActuation.safe_command`)."""
        return np.asarray(self._act.safe_command(), dtype=float).copy()

    def holding_command(self) -> np.ndarray | None:
        """The command that holds the arm at rest where it stands, (dof,), or None where no command does until
        the actuators are filled (valves: vented muscles hold no pose). Motors: the joints' gravity and passive
        torque at rest (`qfrc_bias - qfrc_passive`: the arm's and the patient's segments), saturated to the
        drives' range - what the drives held the arm with when it was placed there."""
        if self._desc.actuator_kind != "motor_torque":
            return None
        mujoco.mj_forward(self.model, self.data)
        tau = self.data.qfrc_bias[: self._dof] - self.data.qfrc_passive[: self._dof]
        return np.clip(tau, self._u_lo, self._u_hi)

    def restart_clock(self) -> None:
        """Plant time restarts at 0 where the arm is now (the arm, the actuators and the sensor noise carry on):
        a run whose arm was placed before it (`sim.session.placement`) starts its clock, and the virtual
        patient's, there."""
        self.data.time = 0.0
        self._steps = 0
        if self._patient is not None and callable(getattr(self._patient, "reset", None)):
            self._patient.reset()

    def close(self) -> None:
        self._patient = None

    # ------------------------------------------------------------------ extras
    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def actuation(self):
        return self._act

    def set_patient(self, patient) -> None:
        """Attach a virtual patient (`torque(t_s, q, qdot, x_ee, jac) -> (dof,) N m`), or None to detach."""
        if patient is not None and not callable(getattr(patient, "torque", None)):
            raise TypeError("patient must have a torque(t_s, q, qdot, x_ee, jac) method")
        self._patient = patient
        # a patient that hands out its own float64 (dof,) buffer (sim.patient.VirtualPatient) skips a copy
        # and the checks; its finiteness is still checked below
        # (only when `torque` is VirtualPatient's own, so that a subclass overriding it is still called)
        tv = getattr(patient, "torque_view", None) if patient is not None else None
        if tv is not None and getattr(type(patient).torque, "__qualname__", "") != "VirtualPatient.torque":
            tv = None
        self._ptorque = tv
        if patient is None and not self._has_force:
            self._tau_ext[:] = 0.0

    def set_hand_force(self, f_world_n: np.ndarray | None) -> None:
        """External force at the hand, (3,) N in the world frame (z up), applied as J^T f; None clears it."""
        if f_world_n is None:
            self._f_hand[:] = 0.0
            self._has_force = False
            if self._patient is None:
                self._tau_ext[:] = 0.0
            return
        f = np.asarray(f_world_n, dtype=float).reshape(-1)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise ValueError(f"f_world_n must be a finite (3,) vector in N, got {f_world_n!r}")
        if float(np.abs(f).max()) > 1000.0:
            raise ValueError(f"f_world_n must stay within 1000 N per axis, got {f.tolist()}")
        self._f_hand[:] = f
        self._has_force = bool(np.any(f))
        if not self._has_force and self._patient is None:
            self._tau_ext[:] = 0.0

    def set_joint_torque(self, tau_nm: np.ndarray | None) -> None:
        """External disturbance torque on the joints, (dof,) N m (a bump on the frame, not through the
        cuffs: the interaction sensors do not see it); None clears it."""
        if tau_nm is None:
            self._tau_dist[:] = 0.0
            return
        t = np.asarray(tau_nm, dtype=float).reshape(-1)
        if t.shape != (self._dof,) or not np.all(np.isfinite(t)) or float(np.abs(t).max()) > 1000.0:
            raise ValueError(f"tau_nm must be a finite ({self._dof},) vector within 1000 N m, got {tau_nm!r}")
        self._tau_dist[:] = t

    def jacobian(self) -> np.ndarray:
        """Translational Jacobian of the hand site at the current state, (3, dof) m/rad (copy)."""
        mujoco.mj_jacSite(self.model, self.data, self._jac, None, self._sid)
        return self._jac.copy()

    def actuator_torque(self) -> np.ndarray:
        """Joint torque of the actuators in the last step, (dof,) N m (copy)."""
        return np.asarray(self._qfrc) - self._tau_ext - self._tau_dist

    def true_tau_h(self) -> np.ndarray:
        """Interaction torque of the last step before sensor noise, (dof,) N m (copy)."""
        return self._tau_ext.copy()

    # ------------------------------------------------------------------ internals
    def _patient_torque(self) -> np.ndarray:
        """Jacobian of the hand site at the current state (into self._jac) and the patient's torque (or zeros)."""
        d = self.data
        mujoco.mj_jacSite(self.model, d, self._jac, None, self._sid)
        if self._patient is None:
            return self._zeros
        q_ro, qdot_ro, x_ro = self._ro
        if self._ptorque is not None:
            tp = self._ptorque(d.time, q_ro, qdot_ro, x_ro, self._jac_ro)
        else:
            tp = self._patient.torque(d.time, q_ro, qdot_ro, x_ro, self._jac_ro)
        if type(tp) is not np.ndarray or tp.dtype != np.float64:
            tp = np.asarray(tp, dtype=float)
        if tp.shape != (self._dof,):
            raise PlantError(f"patient torque must be a ({self._dof},) vector, got shape {tp.shape}")
        return tp

    def _external_torque(self) -> None:
        tp = self._patient_torque()
        if not _external(tp, self._jac, self._f_hand, self._has_force, self._tau_ext):
            raise PlantError(f"patient torque must be finite, got {tp!r}")

    def _refill_noise(self) -> None:
        self._noise[:] = self._rng.standard_normal((_NOISE_BLOCK, self._dof))
        self._noise *= self._noise_std * self._lever
        self._noise_i = 0

    def _fail(self, code: int, nwarn: int) -> None:
        if code == 1:
            why = "non-finite state (NaN/Inf)"
        elif code == 2:
            why = f"diverging: |qacc| > {self._qacc_max:g} rad/s^2 or |qvel| > {self._qvel_max:g} rad/s"
        else:
            names = [mujoco.mjtWarning(i).name for i in range(len(self._warn)) if self._warn[i]]
            why = f"MuJoCo warning {names}"
        self._warn_count = nwarn
        self._broken = f"{why} at t = {self.data.time:.4f} s"
        raise PlantError(self._broken)
