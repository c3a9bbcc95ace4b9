"""Joint-space PID with output limits and anti-windup (seed 000 section 4.1 gains as the pam3 default).

    params = PidParams.pam3_seed()                # kP = 0.001, kI = 0.2, kD = 0 (V per deg of error)
    state = init_state(params, dof=3, u0=None)    # u0: the command in force (bumpless: the integral starts there)
    state, u, telemetry = step(params, state, q_ref, q, dt)

Law, per joint (e in the unit `error_unit`, "deg" for the seed's gains; q, q_ref are rad):

    e = k (q_ref - q),   k = 180/pi for "deg", 1 for "rad"
    P = kp e,   I += ki e dt (anti-windup below),   D = -kd d(k q)/dt  (on the measurement, first-order
    filtered with time constant `d_filter_s`, so a step of the reference gives no derivative kick)
    u = clip(u_bias + P + I + D, u_min, u_max)

A lost sample (q or q_ref not finite on a joint) holds that joint's loop: P uses the last error, the
integral does not move, D holds; the derivative needs two valid measurements in a row, so a lost first
sample gives no kick.

Anti-windup (clamping): the integral grows only until the output reaches its limit in the direction the
error pushes, never beyond it, and the integral term itself stays within [u_min - u_bias, u_max - u_bias]
(simple-pid's clamp). Telemetry: the P, I, D components, the unsaturated and saturated outputs.

Seed 000 prints kP = 0.001, kI = 0.2, kD = 0 on the valve voltage without units. With the error in rad the
integral gain would move the valve by 0.0035 V per second per degree (the arm would never track a 0.05 Hz
sine); with the error in degrees the loop crosses over near 1-2 rad/s, which gives the seed's ~1.2-1.5 deg
RMSE. So the gains are per degree and the default `error_unit` is "deg".

| seed 000 | what | here |
|---|---|---|
| section 4.1 | PID on the valve voltage, kP = 0.001, kI = 0.2, kD = 0 | `PidParams.pam3_seed`, `step` |
| eq. 37 | RMSE of the tracking (Table 3) | `outcomes.metrics.rmse` (not here) |

Pure numpy, compiled with numba (`controllers._jit`): no MuJoCo, no I/O, no clock. Must not import `sim` or
`backend`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from controllers._jit import KernelState, jit
from controllers.params import check_number, check_vector

__all__ = ["PidParams", "PidState", "init_state", "state_fields", "step", "PAM3_SEED_GAINS"]

PAM3_SEED_GAINS = {"kp": 0.001, "ki": 0.2, "kd": 0.0}  # seed 000 section 4.1, V per deg (see docstring)
_UNITS = {"deg": 180.0 / math.pi, "rad": 1.0}


@dataclass(frozen=True)
class PidParams:
    """PID gains and limits. Gains are per `error_unit` of error: kp in [u]/unit, ki in [u]/(unit s),
    kd in [u] s/unit. `u_min`, `u_max`: output limits ((dof,) or one number; V for valves, N m for motors).
    `u_bias`: constant offset added to the output. `d_filter_s`: derivative low-pass time constant, s."""

    kp: npt.NDArray[np.float64] | float = 0.001
    ki: npt.NDArray[np.float64] | float = 0.2
    kd: npt.NDArray[np.float64] | float = 0.0
    u_min: npt.NDArray[np.float64] | float = 0.0
    u_max: npt.NDArray[np.float64] | float = 10.0
    u_bias: npt.NDArray[np.float64] | float = 0.0
    error_unit: str = "deg"
    d_filter_s: float = 0.005
    dof: int | None = None

    def __post_init__(self) -> None:
        if self.error_unit not in _UNITS:
            raise ValueError(f"error_unit must be one of {sorted(_UNITS)}, got {self.error_unit!r}")
        if self.dof is not None and not (isinstance(self.dof, int) and 1 <= self.dof <= 16):
            raise ValueError(f"dof must be an integer in [1, 16], got {self.dof!r}")
        for name in ("kp", "ki", "kd"):
            object.__setattr__(self, name, check_vector(name, getattr(self, name), self.dof))
        for name in ("u_min", "u_max", "u_bias"):
            object.__setattr__(self, name, check_vector(name, getattr(self, name), self.dof, -1e6, 1e6))
        if np.any(np.asarray(self.u_min) >= np.asarray(self.u_max)):  # both (n,) arrays by now
            raise ValueError(
                f"u_min must be below u_max, got u_min={np.asarray(self.u_min).tolist()}, "
                f"u_max={np.asarray(self.u_max).tolist()}"
            )
        object.__setattr__(self, "d_filter_s", check_number("d_filter_s", self.d_filter_s))

    @classmethod
    def pam3_seed(cls, **overrides: Any) -> PidParams:
        """Seed 000 section 4.1: kP = 0.001, kI = 0.2, kD = 0 V/deg, output 0-10 V."""
        return cls(**{**PAM3_SEED_GAINS, "u_min": 0.0, "u_max": 10.0, "error_unit": "deg", **overrides})

    def with_gains(self, **gains: Any) -> PidParams:
        return replace(self, **gains)

    @property
    def error_scale(self) -> float:
        return _UNITS[self.error_unit]


def state_fields(dof: int) -> list[tuple[Any, ...]]:
    """Parameters in use, (dof,) each: kp, ki, kd, u_min, u_max, u_bias; error_scale (the `error_unit`'s
    factor) and d_filter_s. State (dof,): integral [u]; y_prev the last measurement in error units (NaN for a
    joint with no valid one yet: its derivative starts from the first); d_filt the filtered derivative
    term; started (whether a step has run). Outputs (dof,): u, u_unsat (before the limits), p, e (the last
    error, error units)."""
    vec = ("f8", (dof,))
    return (
        [(k, *vec) for k in ("kp", "ki", "kd", "u_min", "u_max", "u_bias")]
        + [("error_scale", "f8"), ("d_filter_s", "f8")]
        + [(k, *vec) for k in ("integral", "y_prev", "d_filt", "u", "u_unsat", "p", "e")]
        + [("started", "?")]
    )


class PidState(KernelState):
    """The fields of `state_fields`; `record` is what the kernel takes. `params`: the parameters loaded.
    Updated in place by `step`; `telemetry` names the output fields."""

    # the fields of `state_fields`, views into `record` (set by KernelState; a scalar field as a (1,) array)
    kp: npt.NDArray[np.float64]
    ki: npt.NDArray[np.float64]
    kd: npt.NDArray[np.float64]
    u_min: npt.NDArray[np.float64]
    u_max: npt.NDArray[np.float64]
    u_bias: npt.NDArray[np.float64]
    error_scale: npt.NDArray[np.float64]
    d_filter_s: npt.NDArray[np.float64]
    integral: npt.NDArray[np.float64]
    y_prev: npt.NDArray[np.float64]
    d_filt: npt.NDArray[np.float64]
    u: npt.NDArray[np.float64]
    u_unsat: npt.NDArray[np.float64]
    p: npt.NDArray[np.float64]
    e: npt.NDArray[np.float64]
    started: npt.NDArray[np.bool_]

    def __init__(self, dof: int) -> None:
        super().__init__(state_fields(dof))
        self.params: PidParams | None = None
        self.telemetry: dict[str, npt.NDArray[np.float64]] = {
            "error": self.e,
            "p": self.p,
            "i": self.integral,
            "d": self.d_filt,
            "u_unsat": self.u_unsat,
            "u": self.u,
        }


def _load(params: PidParams, state: PidState) -> None:
    for name in ("kp", "ki", "kd", "u_min", "u_max", "u_bias"):
        arr = np.asarray(getattr(params, name), dtype=float)
        if arr.shape[0] not in (1, state.u.shape[0]):
            raise ValueError(f"{name} has {arr.shape[0]} values for {state.u.shape[0]} joints")
        getattr(state, name)[:] = arr
    state.error_scale[0] = params.error_scale
    state.d_filter_s[0] = params.d_filter_s
    state.params = params


def init_state(params: PidParams, dof: int, u0: npt.ArrayLike | None = None) -> PidState:
    """Fresh state; with `u0` ((dof,) current command) the integral starts there, so switching to this
    controller is bumpless (first output = u0 at zero error)."""
    st = PidState(dof)
    _load(params, st)
    if u0 is not None:
        st.integral[:] = np.asarray(u0, dtype=float).reshape(dof) - st.u_bias
    st.y_prev[:] = np.nan  # no measurement yet (the derivative starts from the first valid one)
    return st


@jit
def _kernel(  # pragma: no cover - compiled
    record: npt.NDArray[np.void], dt: float, q_ref: npt.NDArray[np.float64], q: npt.NDArray[np.float64]
) -> None:
    s = record[0]
    integral = s.integral
    y_prev = s.y_prev
    d_filt = s.d_filt
    e_out = s.e
    scale = s.error_scale
    d_filter_s = s.d_filter_s
    started = s.started
    for i in range(q.shape[0]):
        kp = s.kp[i]
        ki = s.ki[i]
        kd = s.kd[i]
        umin = s.u_min[i]
        umax = s.u_max[i]
        bias = s.u_bias[i]
        y = q[i] * scale
        e = q_ref[i] * scale - y
        # a lost sample (q or q_ref not finite) holds the loop, never poisons it: the last error stands in
        # for P, the integral does not move, and D holds its last value
        lost = not math.isfinite(e)
        if lost:
            e = e_out[i]
        y_ok = math.isfinite(y)
        if not y_ok:
            y = y_prev[i]
        p = kp * e
        d = 0.0
        if kd != 0.0 and started:
            if y_ok and math.isfinite(y_prev[i]):
                raw = -kd * (y - y_prev[i]) / dt
                a = dt / (d_filter_s + dt)
                d = d_filt[i] + a * (raw - d_filt[i])
            else:  # no two valid measurements in a row yet: no derivative kick
                d = d_filt[i]
        lo = umin - bias
        hi = umax - bias
        i_old = integral[i]
        i_new = i_old if lost else i_old + ki * e * dt
        # anti-windup: grow only until the output reaches its limit in the error's direction
        head_hi = umax - bias - p - d
        head_lo = umin - bias - p - d
        if e > 0.0:
            cap = head_hi if head_hi > i_old else i_old
            if i_new > cap:
                i_new = cap
        elif e < 0.0:
            cap = head_lo if head_lo < i_old else i_old
            if i_new < cap:
                i_new = cap
        if i_new > hi:
            i_new = hi
        elif i_new < lo:
            i_new = lo
        integral[i] = i_new
        un = bias + p + i_new + d
        s.u_unsat[i] = un
        if un > umax:
            un = umax
        elif un < umin:
            un = umin
        s.u[i] = un
        d_filt[i] = d
        y_prev[i] = y
        s.p[i] = p
        e_out[i] = e
    s.started = True


def step(
    params: PidParams, state: PidState, q_ref: npt.ArrayLike, q: npt.ArrayLike, dt: float
) -> tuple[PidState, npt.NDArray[np.float64], dict[str, npt.NDArray[np.float64]]]:
    """One control period. q_ref, q: (dof,) rad; dt: s. Returns (state, u (dof,), telemetry dict).

    The state is updated in place and returned; `u` and the telemetry arrays are its fields (copy them to
    keep them past the next step). New `params` (another object than the state's) are loaded first."""
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be finite and > 0 s, got {dt}")
    if state.params is not params:
        _load(params, state)
    qr = q_ref if isinstance(q_ref, np.ndarray) and q_ref.dtype == np.float64 else np.asarray(q_ref, float)
    qq = q if isinstance(q, np.ndarray) and q.dtype == np.float64 else np.asarray(q, float)
    n = state.integral.shape[0]
    if qq.shape != (n,) or qr.shape != (n,):
        raise ValueError(f"q and q_ref must have shape ({n},), got {qq.shape} and {qr.shape}")
    _kernel(state.record, dt, qr, qq)
    return state, state.u, state.telemetry
