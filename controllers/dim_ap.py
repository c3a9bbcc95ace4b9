"""DIM+AP: direct inverse Prandtl-Ishlinskii feedforward with adaptive-projection weights (seed 000 eq. 31-36).

    params = DimApParams.pam3_seed(theta_max_deg=(47.7, 78.6, 105.6))
    state = init_state(params, dof=3, u0=None)    # u0: the command in force, taken over at the first step
    state, u, telemetry = step(params, state, q_ref, q, dt)

Per joint, with the desired angle theta_d = q_ref in degrees (the seed's unit):

    play operators (eq. 31, 34):  u_r,i(t) = max(theta_d(t) - r_i, min(theta_d(t) + r_i, u_r,i(t - T)))
    initial value (eq. 32):       u_r,i(0) = max(theta_d(0) - r_i, min(theta_d(0) + r_i, 0))
    thresholds (eq. 35):          r_i = (i - 1) / (2n) * theta_max,  i = 1..n   (r_1 = 0: the identity)
    inverse PI model (eq. 34):    u(t) = w(t)^T u_r(t)                              -> valve voltage, V
    projection update (eq. 36):   w(t) = w(t - T) + gamma u_r(t - T) e(t - T) / (||u_r(t - T)||^2 + eps)
                                  e = theta_d - theta (deg)

The model maps the desired trajectory directly to the command (no offline identification, no inversion);
the projection update adapts it from the tracking error. Each update changes the output at the same input
by exactly gamma e ||u_r||^2 / (||u_r||^2 + eps), so gamma acts like an integral gain of gamma / T V per
(deg s) spread over the operators' memory of the trajectory's turning points.

Our additions, documented because the seed does not state them: the output is clipped to
[u_min, u_max]; while it is clipped the update that would push it further out is skipped (anti-windup);
`w0` sets the initial weights (default all zero: the model starts from nothing, as the seed claims).

| seed 000 | what | here |
|---|---|---|
| eq. 31 | play (backlash) operator | `play`, `_kernel` |
| eq. 32 | play operator at t = 0 | `_kernel` (first step), `PIModel` |
| eq. 33 | static PI model y = W^T y_R | `PIModel` |
| eq. 34 | inverse PI model: theta_d through the operators to the valve voltage | `step`, `_kernel` |
| eq. 35 | thresholds r_i | `thresholds`, `DimApParams` |
| eq. 36 | projection update of the weights | `_kernel` |

Pure numpy, compiled with numba (`controllers._jit`): no MuJoCo, no I/O, no clock. Must not import `sim` or
`backend`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controllers._jit import KernelState, jit
from controllers.params import PARAMS, check_number, check_vector

__all__ = ["DimApParams", "DimApState", "PIModel", "init_state", "play", "state_fields", "step", "thresholds"]

_DEG = 180.0 / math.pi


@dataclass(frozen=True)
class DimApParams:
    """n_operators: n (1..32); gamma: projection gain (0, 2) (eq. 36); eps: > 0 (eq. 36);
    theta_max_deg: (dof,) joint range used by eq. 35, deg; u_min/u_max: output limits ((dof,) or one number,
    V); w0: initial weights, one number for every weight, or (n,) or (dof, n)."""

    # after __post_init__ theta_max_deg, u_min, u_max are (dof,) arrays and w0 a (dof, n) array
    theta_max_deg: npt.NDArray[np.float64] | tuple[float, ...] = (47.7, 78.6, 105.6)
    n_operators: int = 6
    gamma: float = 0.00016
    eps: float = 1e-4
    u_min: npt.NDArray[np.float64] | float = 0.0
    u_max: npt.NDArray[np.float64] | float = 10.0
    w0: npt.NDArray[np.float64] | float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.n_operators, (bool, np.bool_)) or not isinstance(
            self.n_operators, (int, np.integer)
        ):
            raise ValueError(
                f"n_operators must be an integer in {PARAMS['n_operators'].range_text()}, "
                f"got {self.n_operators!r}"
            )
        check_number("n_operators", self.n_operators)
        object.__setattr__(self, "gamma", check_number("gamma", self.gamma))
        object.__setattr__(self, "eps", check_number("eps", self.eps))
        tm = check_vector("theta_max_deg", self.theta_max_deg, None, 0.0, 360.0, lo_open=True)
        object.__setattr__(self, "theta_max_deg", tm)
        dof = tm.shape[0]
        lo = check_vector("u_min", self.u_min, dof, -1e6, 1e6)
        hi = check_vector("u_max", self.u_max, dof, -1e6, 1e6)
        if np.any(lo >= hi):
            raise ValueError(f"u_min must be below u_max, got u_min={lo.tolist()}, u_max={hi.tolist()}")
        object.__setattr__(self, "u_min", lo)
        object.__setattr__(self, "u_max", hi)
        w0 = np.asarray(self.w0, dtype=float)
        n = int(self.n_operators)
        try:
            w0 = np.broadcast_to(w0, (dof, n)).copy()
        except ValueError:
            raise ValueError(f"w0 must be one number, ({n},) or ({dof}, {n}), got shape {w0.shape}") from None
        if not np.all(np.isfinite(w0)) or np.any(np.abs(w0) > 1e3):
            raise ValueError("w0 must be finite and within [-1000, 1000]")
        object.__setattr__(self, "w0", w0)
        object.__setattr__(self, "n_operators", n)

    @classmethod
    def pam3_seed(cls, **overrides: Any) -> DimApParams:
        """Seed 000: n = 6, gamma = 0.00016, eps = 1e-4, theta_max = the pam3 joint ranges, 0-10 V."""
        return cls(
            **{
                "theta_max_deg": (47.7, 78.6, 105.6),
                "n_operators": 6,
                "gamma": 0.00016,
                "eps": 1e-4,
                "u_min": 0.0,
                "u_max": 10.0,
                **overrides,
            }
        )

    @property
    def dof(self) -> int:
        return int(np.shape(self.theta_max_deg)[0])

    @property
    def r(self) -> npt.NDArray[np.float64]:
        """(dof, n) thresholds of eq. 35, deg."""
        return thresholds(self.theta_max_deg, self.n_operators)


def thresholds(theta_max_deg: npt.ArrayLike, n: int) -> npt.NDArray[np.float64]:
    """Eq. 35: r_i = (i - 1) / (2n) * theta_max, (dof, n) deg."""
    i = np.arange(n, dtype=float)
    r: npt.NDArray[np.float64] = np.asarray(theta_max_deg, dtype=float).reshape(-1, 1) * (i / (2.0 * n))
    return r


def play(
    x: npt.NDArray[np.float64], r: npt.NDArray[np.float64], y_prev: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Play (backlash) operator, eq. 31: max(x - r, min(x + r, y_prev)). Shapes broadcast."""
    return np.maximum(x - r, np.minimum(x + r, y_prev))


@dataclass
class PIModel:
    """A static (fixed-weight) Prandtl-Ishlinskii model, eq. 31-33: y = W^T y_R(x). For tests and analysis.
    r: (n,) thresholds; w: (n,) weights."""

    r: npt.NDArray[np.float64]
    w: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64] | None = None

    def __call__(self, x: float) -> float:
        xr = np.full_like(self.r, float(x))
        if self.y is None:
            self.y = play(xr, self.r, np.zeros_like(self.r))  # eq. 32
        else:
            self.y = play(xr, self.r, self.y)
        return float(self.w @ self.y)


def state_fields(dof: int) -> list[tuple[Any, ...]]:
    """Parameters in use: gamma, eps; u_min, u_max (dof,) V. State: e (dof,) the last error, deg; started
    (whether the operators hold a previous step). Outputs (dof,): u (V, clipped), u_model (V, before the
    clip). The weights w and the operator outputs ur, (dof, n) each, are arrays of their own: their size
    follows n_operators, which a therapist may change in a session (a record of that size would be
    compiled anew)."""
    vec = ("f8", (dof,))
    return [
        ("gamma", "f8"),
        ("eps", "f8"),
        ("u_min", *vec),
        ("u_max", *vec),
        ("e", *vec),
        ("u", *vec),
        ("u_model", *vec),
        ("started", "?"),
    ]


class DimApState(KernelState):
    """The fields of `state_fields`, and w (dof, n) weights, ur (dof, n) operator outputs of the last step
    (deg), r (dof, n) the thresholds of eq. 35 (deg); u0: (dof,) command to take over at the first step
    (None: none). `params`: the parameters loaded. Updated in place by `step`."""

    # the fields of `state_fields`, views into `record` (set by KernelState; a scalar field as a (1,) array)
    gamma: npt.NDArray[np.float64]
    eps: npt.NDArray[np.float64]
    u_min: npt.NDArray[np.float64]
    u_max: npt.NDArray[np.float64]
    e: npt.NDArray[np.float64]
    u: npt.NDArray[np.float64]
    u_model: npt.NDArray[np.float64]
    started: npt.NDArray[np.bool_]

    def __init__(self, params: DimApParams, dof: int) -> None:
        super().__init__(state_fields(dof))
        n = params.n_operators
        self.w = np.ascontiguousarray(np.array(params.w0, dtype=float))  # a copy
        self.ur = np.zeros((dof, n))
        self.r = np.ascontiguousarray(params.r)
        self.u0: npt.NDArray[np.float64] | None = None
        self.params: DimApParams | None = None
        self.telemetry: dict[str, npt.NDArray[np.float64]] = {
            "error": self.e,
            "u_model": self.u_model,
            "u": self.u,
            "w": self.w,
            "ur": self.ur,
        }


def _load(params: DimApParams, state: DimApState) -> None:
    if params.r.shape != state.w.shape:
        raise ValueError(f"params have {params.r.shape} operators, the state {state.w.shape}")
    state.r[:] = params.r
    state.gamma[0], state.eps[0] = params.gamma, params.eps
    state.u_min[:], state.u_max[:] = params.u_min, params.u_max
    state.params = params


def init_state(params: DimApParams, dof: int, u0: npt.ArrayLike | None = None) -> DimApState:
    """Fresh state with the weights `params.w0`. The operators are initialised by eq. 32 from the first
    step's reference.

    `u0` ((dof,) V, the command applied when this law takes over a running device): at the first step the
    weights are moved, per joint, to the nearest weights (least change) that give u0 at that step's
    operators, w += u_r (u0 - w^T u_r) / (||u_r||^2 + eps) - one projection step of eq. 36's form onto
    the output u0. Without it a fresh model starts from its initial weights (all zero by default) and
    takes over a device holding the arm up by dropping the command to zero; with it the first output is
    u0 (within the limits; a joint whose reference sits at 0, where every operator is 0, keeps w)."""
    if dof != params.dof:
        raise ValueError(f"dof {dof} does not match theta_max_deg of {params.dof} joints")
    st = DimApState(params, dof)
    _load(params, st)
    if u0 is not None:
        u0a = np.asarray(u0, dtype=float).reshape(-1)
        if u0a.shape != (dof,) or not np.all(np.isfinite(u0a)):
            raise ValueError(f"u0 must be {dof} finite numbers (V), got {u0a.tolist()}")
        st.u0 = np.clip(u0a, params.u_min, params.u_max)
    return st


@jit
def _kernel(  # pragma: no cover - compiled
    record: npt.NDArray[np.void],
    r: npt.NDArray[np.float64],
    w: npt.NDArray[np.float64],
    ur: npt.NDArray[np.float64],
    q_ref: npt.NDArray[np.float64],
    q: npt.NDArray[np.float64],
) -> None:
    s = record[0]
    deg = 180.0 / math.pi
    e_prev = s.e
    u = s.u
    u_model = s.u_model
    umin = s.u_min
    umax = s.u_max
    gamma = s.gamma
    eps = s.eps
    started = s.started
    n = r.shape[1]
    for i in range(r.shape[0]):
        th_d = q_ref[i] * deg
        if not math.isfinite(th_d):
            # no reference: hold the output and the model, skip learning from this sample
            e_prev[i] = 0.0
            continue
        if started:
            ep = e_prev[i]
            hold = (u[i] >= umax[i] and ep > 0.0) or (u[i] <= umin[i] and ep < 0.0)
            if not hold:
                norm = eps
                for j in range(n):
                    norm += ur[i, j] * ur[i, j]
                g = gamma * ep / norm  # eq. 36
                for j in range(n):
                    w[i, j] += g * ur[i, j]
            for j in range(n):  # eq. 31 / 34
                a = th_d + r[i, j]
                y = ur[i, j] if ur[i, j] < a else a
                b = th_d - r[i, j]
                ur[i, j] = y if y > b else b
        else:
            for j in range(n):  # eq. 32
                a = th_d + r[i, j]
                y = 0.0 if 0.0 < a else a
                b = th_d - r[i, j]
                ur[i, j] = y if y > b else b
        acc = 0.0
        for j in range(n):
            acc += w[i, j] * ur[i, j]
        u_model[i] = acc
        v = acc
        if v > umax[i]:
            v = umax[i]
        elif v < umin[i]:
            v = umin[i]
        u[i] = v
        e = th_d - q[i] * deg
        e_prev[i] = e if math.isfinite(e) else 0.0
    s.started = True


def _take_over(params: DimApParams, state: DimApState, qr: npt.NDArray[np.float64]) -> None:
    """After the first step: project each joint's weights onto the output u0 at its operators (see
    init_state), then the output and model output as the kernel would have given with those weights."""
    ur, w = state.ur, state.w
    fin = np.isfinite(qr)
    gap = np.where(fin, state.u0 - np.einsum("ij,ij->i", w, ur), 0.0)
    w += ur * (gap / (np.einsum("ij,ij->i", ur, ur) + params.eps))[:, None]
    model = np.einsum("ij,ij->i", w, ur)
    state.u_model[fin] = model[fin]
    state.u[fin] = np.clip(model, params.u_min, params.u_max)[fin]
    state.u0 = None


def step(
    params: DimApParams, state: DimApState, q_ref: npt.ArrayLike, q: npt.ArrayLike, dt: float
) -> tuple[DimApState, npt.NDArray[np.float64], dict[str, npt.NDArray[np.float64]]]:
    """One control period. q_ref, q: (dof,) rad; dt: s (the seed's T; the law is per sample).
    Returns (state, u (dof,) V, telemetry). The state is updated in place and returned; `u` and the
    telemetry arrays are its fields (copy them to keep them past the next step). New `params` (another
    object than the state's) are loaded first."""
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be finite and > 0 s, got {dt}")
    if state.params is not params:
        _load(params, state)
    qr = q_ref if isinstance(q_ref, np.ndarray) and q_ref.dtype == np.float64 else np.asarray(q_ref, float)
    qq = q if isinstance(q, np.ndarray) and q.dtype == np.float64 else np.asarray(q, float)
    n = state.w.shape[0]
    if qq.shape != (n,) or qr.shape != (n,):
        raise ValueError(f"q and q_ref must have shape ({n},), got {qq.shape} and {qr.shape}")
    first = not state.started[0]
    _kernel(state.record, state.r, state.w, state.ur, qr, qq)
    if first and state.u0 is not None:
        _take_over(params, state, qr)
    return state, state.u, state.telemetry
