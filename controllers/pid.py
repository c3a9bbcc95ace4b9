"""Joint-space PID with output limits and anti-windup (seed 000 section 4.1 gains as the pam3 default).

    params = PidParams.pam3_seed()                # kP = 0.001, kI = 0.2, kD = 0 (V per deg of error)
    state = init_state(params, dof=3)
    state, u, telemetry = step(params, state, q_ref, q, dt)

Law, per joint (e in the unit `error_unit`, "deg" for the seed's gains; q, q_ref are rad):

    e = k (q_ref - q),   k = 180/pi for "deg", 1 for "rad"
    P = kp e,   I += ki e dt (anti-windup below),   D = -kd d(k q)/dt  (on the measurement, first-order
    filtered with time constant `d_filter_s`, so a step of the reference gives no derivative kick)
    u = clip(u_bias + P + I + D, u_min, u_max)

Anti-windup (clamping): the integral grows only until the output reaches its limit in the direction the
error pushes, never beyond it, and the integral term itself stays within [u_min - u_bias, u_max - u_bias]
(simple-pid's clamp). Telemetry: the P, I, D components, the unsaturated and saturated outputs.

Seed 000 prints kP = 0.001, kI = 0.2, kD = 0 on the valve voltage without units. With the error in rad the
integral gain would move the valve by 0.0035 V per second per degree (the arm would never track a 0.05 Hz
sine); with the error in degrees the loop crosses over near 1-2 rad/s, which gives the seed's ~1.2-1.5 deg
RMSE. So the gains are per degree and the default `error_unit` is "deg".

Pure numpy: no MuJoCo, no I/O, no clock. Must not import `sim` or `backend`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = ["PidParams", "PidState", "init_state", "step", "PAM3_SEED_GAINS"]

PAM3_SEED_GAINS = {"kp": 0.001, "ki": 0.2, "kd": 0.0}      # seed 000 section 4.1, V per deg (see docstring)
_UNITS = {"deg": 180.0 / math.pi, "rad": 1.0}


def _vec(name: str, value, dof: int | None, lo: float, hi: float) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float)).reshape(-1)
    if dof is not None and arr.shape[0] not in (1, dof):
        raise ValueError(f"{name} must be one number or {dof} numbers, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)) or np.any(arr < lo) or np.any(arr > hi):
        raise ValueError(f"{name} must be finite and in [{lo}, {hi}], got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class PidParams:
    """PID gains and limits. Gains are per `error_unit` of error: kp in [u]/unit, ki in [u]/(unit s),
    kd in [u] s/unit. `u_min`, `u_max`: output limits ((dof,) or one number; V for valves, N m for motors).
    `u_bias`: constant offset added to the output. `d_filter_s`: derivative low-pass time constant, s."""

    kp: np.ndarray | float = 0.001
    ki: np.ndarray | float = 0.2
    kd: np.ndarray | float = 0.0
    u_min: np.ndarray | float = 0.0
    u_max: np.ndarray | float = 10.0
    u_bias: np.ndarray | float = 0.0
    error_unit: str = "deg"
    d_filter_s: float = 0.005
    dof: int | None = None

    def __post_init__(self) -> None:
        if self.error_unit not in _UNITS:
            raise ValueError(f"error_unit must be one of {sorted(_UNITS)}, got {self.error_unit!r}")
        if self.dof is not None and not (isinstance(self.dof, int) and 1 <= self.dof <= 16):
            raise ValueError(f"dof must be an integer in [1, 16], got {self.dof!r}")
        for name in ("kp", "ki", "kd"):
            object.__setattr__(self, name, _vec(name, getattr(self, name), self.dof, 0.0, 1e6))
        for name in ("u_min", "u_max", "u_bias"):
            object.__setattr__(self, name, _vec(name, getattr(self, name), self.dof, -1e6, 1e6))
        if np.any(np.asarray(self.u_min) >= np.asarray(self.u_max)):
            raise ValueError(f"u_min must be below u_max, got u_min={self.u_min.tolist()}, "
                             f"u_max={self.u_max.tolist()}")
        if not (isinstance(self.d_filter_s, (int, float)) and 0.0 <= self.d_filter_s <= 1.0):
            raise ValueError(f"d_filter_s must be in [0, 1] s, got {self.d_filter_s!r}")

    @classmethod
    def pam3_seed(cls, **overrides) -> "PidParams":
        """Seed 000 section 4.1: kP = 0.001, kI = 0.2, kD = 0 V/deg, output 0-10 V."""
        return cls(**{**PAM3_SEED_GAINS, "u_min": 0.0, "u_max": 10.0, "error_unit": "deg", **overrides})

    def with_gains(self, **gains) -> "PidParams":
        return replace(self, **gains)

    @property
    def error_scale(self) -> float:
        return _UNITS[self.error_unit]


@dataclass
class PidState:
    """integral: (dof,) integral term ([u]); y_prev: (dof,) last measurement in error units;
    d_filt: (dof,) filtered derivative term; started: whether y_prev is valid."""

    integral: np.ndarray
    y_prev: np.ndarray
    d_filt: np.ndarray
    started: bool = False
    telemetry: dict = field(default_factory=dict)


def init_state(params: PidParams, dof: int, u0: np.ndarray | None = None) -> PidState:
    """Fresh state; with `u0` ((dof,) current command) the integral starts there, so switching to this
    controller is bumpless (first output = u0 at zero error)."""
    integral = np.zeros(dof)
    if u0 is not None:
        integral = np.asarray(u0, dtype=float).reshape(dof) - np.broadcast_to(params.u_bias, (dof,))
    return PidState(integral=integral.copy(), y_prev=np.zeros(dof), d_filt=np.zeros(dof))


def step(params: PidParams, state: PidState, q_ref: np.ndarray, q: np.ndarray, dt: float):
    """One control period. q_ref, q: (dof,) rad; dt: s. Returns (state, u (dof,), telemetry dict)."""
    if not (dt > 0.0):
        raise ValueError(f"dt must be > 0 s, got {dt}")
    k = params.error_scale
    y = q * k
    e = q_ref * k - y
    finite = np.isfinite(e)
    e = np.where(finite, e, 0.0)                 # a lost sample holds the loop, never poisons it
    y = np.where(np.isfinite(y), y, state.y_prev)
    p_term = params.kp * e
    if params.kd.any() and state.started:
        raw = -params.kd * (y - state.y_prev) / dt
        a = dt / (params.d_filter_s + dt)
        d_term = state.d_filt + a * (raw - state.d_filt)
    else:
        d_term = np.zeros_like(e)
    lo = params.u_min - params.u_bias
    hi = params.u_max - params.u_bias
    integral = state.integral + params.ki * e * dt
    # anti-windup: the integral may grow only until the output reaches its limit in the error's direction
    # (never beyond; if it was already past, it is not pushed further), and stays within [lo, hi]
    head_hi = params.u_max - params.u_bias - p_term - d_term
    head_lo = params.u_min - params.u_bias - p_term - d_term
    integral = np.where(e > 0, np.minimum(integral, np.maximum(state.integral, head_hi)), integral)
    integral = np.where(e < 0, np.maximum(integral, np.minimum(state.integral, head_lo)), integral)
    integral = np.clip(integral, lo, hi)
    u_unsat = params.u_bias + p_term + integral + d_term
    u = np.clip(u_unsat, params.u_min, params.u_max)
    new = PidState(integral=integral, y_prev=y, d_filt=d_term,
                   started=True)
    tel = {"error": e, "p": p_term, "i": integral, "d": d_term, "u_unsat": u_unsat, "u": u}
    return new, u, tel
