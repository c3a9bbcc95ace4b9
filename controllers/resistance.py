"""Resistance against the patient's progress along the path: a law of our own on top of the admittance.

Seed 001 (section 3.2) names resistance training ("提供一定的阻力实现抗阻运动", provide some resistance for
resistive exercise) without a law. Ours turns the admittance's compensation force (seed 001 eq. 29's F_g)
against the direction of progress, which is the patient's intent along the path:

    F_g' = F_g - R tanh(f_t / R) t

t (3,) the path's unit tangent at X0; f_t N the tangential hand force that gives the tangential speed the
patient's torque alone asks for through eq. 29 (f_t = (J^T t . qdot_from_tau_h) K2 ||J||_F^2 / |J^T t|^2);
R = `resistance_n` N. |R tanh(f_t / R)| <= |f_t|: a patient pushing less than R barely moves the hand, one
pushing harder moves it at the speed of f_t - R, and a patient who stops is never pushed back. The force
is computed from the intent, not from the hand's measured speed: speed feedback through a saturating force
(slope R / 0.02 m/s against K2 = 2 N s/m) made a high-gain loop that, on a switch into resistance while the
arm moved, reversed qdot_d to the speed limit and chattered the command between the torque limits.
R in force follows `resistance_n` with the time constant `ramp_s`, from zero when the law starts. The
admittance's F_g part of qdot_d is corrected by J^T (F_g' - F_g) / (K2 ||J||_F^2) and qdot_d limited again
(`controllers.admittance.limit_speed`).

    state = init_state(params, dof)       # u0 is not used: the law starts from no resistance
    state, F_g_in_force, telemetry = step(params, state, admittance_state, tangent, J, dt)

| seed 001 | what | here |
|---|---|---|
| section 3.2 | resistance training (no equation) | `resistance_update`, `step` |
| eq. 29 | the admittance law whose F_g it turns | `controllers.admittance` |

Pure numpy, compiled with numba (`controllers._jit`): no mujoco, no I/O, no clock. Must not import `sim` or
`backend`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controllers import admittance as adm
from controllers._jit import KernelRecord, KernelState, drop_stale_cache, jit, jit_inline
from controllers.params import check_number

drop_stale_cache(__file__, adm.__file__)  # the kernel inlines the admittance's speed limit

__all__ = ["ResistanceParams", "ResistanceState", "init_state", "resistance_update", "state_fields", "step"]


@dataclass(frozen=True)
class ResistanceParams:
    """resistance_n [0, 100] N: the resistance R; ramp_s [0, 10] s: time constant with which R in force
    follows it (0: at once)."""

    resistance_n: float = 5.0
    ramp_s: float = 0.2

    def __post_init__(self) -> None:
        object.__setattr__(self, "resistance_n", check_number("resistance_n", self.resistance_n))
        object.__setattr__(self, "ramp_s", check_number("ramp_s", self.ramp_s, 0.0, 10.0))


def state_fields(dof: int) -> list[tuple[Any, ...]]:
    """resistance_n N (the target R), r_in_force N (R as ramped), f_t N the intent along the path,
    f_g (3,) N the compensation force in force (F_g'), jt (dof,) m J^T t (scratch)."""
    return [
        ("resistance_n", "f8"),
        ("r_in_force", "f8"),
        ("f_t", "f8"),
        ("f_g", "f8", (3,)),
        ("jt", "f8", (dof,)),
    ]


class ResistanceState(KernelState):
    """The fields of `state_fields`; `record` is what the kernel takes. `params`: the parameters loaded."""

    # the fields of `state_fields`, views into `record` (set by KernelState; a scalar field as a (1,) array)
    resistance_n: npt.NDArray[np.float64]
    r_in_force: npt.NDArray[np.float64]
    f_t: npt.NDArray[np.float64]
    f_g: npt.NDArray[np.float64]
    jt: npt.NDArray[np.float64]

    def __init__(self, dof: int, record: npt.NDArray[np.void] | None = None) -> None:
        super().__init__(state_fields(dof), record)
        self.params: ResistanceParams | None = None


def init_state(
    params: ResistanceParams, dof: int, u0: npt.ArrayLike | None = None, state: ResistanceState | None = None
) -> ResistanceState:
    """A state with no resistance in force yet (R ramps in from zero). `u0` is not used. `state`: restart
    this one in place."""
    s = ResistanceState(dof) if state is None else state
    s.resistance_n[0] = params.resistance_n
    s.r_in_force[0] = 0.0
    s.params = params
    return s


@jit_inline
def resistance_update(  # pragma: no cover - compiled
    s: KernelRecord,
    a: KernelRecord,
    tangent: npt.NDArray[np.float64],
    J: npt.NDArray[np.float64],
    decay: float,
) -> None:
    """One period on the resistance record s and the admittance record a (after its eq. 29 step): R in
    force ramped by `decay` (exp(-dt / ramp_s)), F_g' into s.f_g, a's F_g part and qdot_d corrected."""
    n = J.shape[1]
    for r in range(3):
        s.f_g[r] = a.f_g[r]
    s.r_in_force = s.resistance_n + decay * (s.r_in_force - s.resistance_n)
    inv = 1.0 / (a.K2 * a.jnorm2)
    tjjt = 0.0
    vint = 0.0
    for c in range(n):
        jt = J[0, c] * tangent[0] + J[1, c] * tangent[1] + J[2, c] * tangent[2]
        s.jt[c] = jt
        tjjt += jt * jt
        vint += jt * a.qdot_from_tau_h[c]
    ft = vint / (tjjt * inv) if tjjt > 1e-12 else 0.0
    re = s.r_in_force
    fr = -re * math.tanh(ft / re) if re > 1e-9 else 0.0
    s.f_t = ft
    for r in range(3):
        s.f_g[r] += fr * tangent[r]
    for c in range(n):
        a.qdot_from_F_g[c] += s.jt[c] * fr * inv
        a.qdot_d[c] = a.qdot_from_tau_h[c] + a.qdot_from_F_g[c] + a.qdot_from_K1[c]
    adm.limit_speed(a.qdot_d, a.qmax)


@jit
def _kernel(  # pragma: no cover - compiled
    record: npt.NDArray[np.void],
    admittance_record: npt.NDArray[np.void],
    tangent: npt.NDArray[np.float64],
    J: npt.NDArray[np.float64],
    decay: float,
) -> None:
    resistance_update(record[0], admittance_record[0], tangent, J, decay)


def step(
    params: ResistanceParams,
    state: ResistanceState,
    admittance: adm.AdmittanceState,
    tangent: npt.ArrayLike,
    J: npt.ArrayLike,
    dt: float,
) -> tuple[ResistanceState, npt.NDArray[np.float64], dict[str, npt.NDArray[np.float64]]]:
    """One period after the admittance's own step: tangent (3,) unit path tangent at X0, J (3, dof) m/rad,
    dt s. Updates `admittance` (its qdot_d and F_g part) and returns (state, F_g' (3,) N, telemetry)."""
    if state.params is not params:
        state.resistance_n[0] = params.resistance_n
        state.params = params
    n = state.jt.shape[0]
    if np.shape(tangent) != (3,) or np.shape(J) != (3, n):
        raise ValueError(
            f"tangent must have shape (3,) and J (3, {n}); got {np.shape(tangent)}, {np.shape(J)}"
        )
    decay = math.exp(-dt / params.ramp_s) if params.ramp_s > 0 else 0.0
    _kernel(state.record, admittance.record, np.asarray(tangent, float), np.asarray(J, float), decay)
    return state, state.f_g, {"F_g": state.f_g, "f_t": state.f_t, "resistance_in_force_n": state.r_in_force}
