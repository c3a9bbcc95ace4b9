"""Human-robot admittance law of seed 001 (eq. 28-29), with the sign of the stiffness term corrected.

Seed 001 eq. 28 relates the interaction torque to the end point's motion; solved for the joint velocities
(eq. 29, DESIGN section 2 erratum: as printed the K1 term pushes the end point away from the path, while the
text and Fig. 11/12 pull it back):

    qdot_d = (tau_h + J^T F_g + K1 J^T (X0 - X)) / (K2 ||J||_F^2)

tau_h (n,) N m filtered interaction torque; J (3, n) m/rad positional Jacobian; F_g (3,) N compensation
force at the hand (world frame, z up; seed's F_gy = F_g[2], positive supports the arm); X (3,) m the end
point; X0 (3,) m the nearest point of the reference path; K1 N/m stiffness toward the path; K2 N s/m
damping. Since J J^T / ||J||_F^2 has eigenvalues in [0, 1], the end point moves at most as fast as
(F + K1 (X0 - X)) / K2: K1/K2 (1/s) is the rate at which a deviation is corrected.

The output is limited to +-qdot_max per joint (the device's rated speed) by scaling the whole vector, so
that the hand keeps its direction, and ||J||_F^2 is floored at `jnorm2_min` m^2 (a singular, folded arm
does not make the command blow up). The telemetry's parts (tau_h, F_g, K1) are before the limit.

Sensor noise floor (our addition; `tau_deadband_nm` = 0 is eq. 29 exactly): with K1 = 0 the law integrates
whatever tau_h carries, so force-sensor noise alone makes the arm wander (a random walk of millimetres per
second) after the patient lets go, where the seed's arm "simply stops" (its tau_h is exactly zero). tau_h is
therefore shrunk radially before eq. 29, tau_h' = tau_h max(0, 1 - d / ||tau_h||), d = `tau_deadband_nm`:
a torque vector within the noise floor is no intent, a larger one keeps its direction and loses d of its
norm (continuous in tau_h, so no jump in qdot_d at the threshold).

    state = init_state(params, dof)      # u0 is not used: the law has no memory, a start needs nothing
    state, qdot_d, telemetry = step(params, state, tau_h, J, x, x0, dt)

No allocation; `qdot_d` is the state's field (copy it to keep it).

| seed 001 | what | here |
|---|---|---|
| eq. 28 | interaction torque and the end point's motion | (derivation of eq. 29) |
| eq. 29 | the joint-speed target qdot_d above, the K1 term's sign corrected | `admittance_update`, `step` |

Pure numpy, compiled with numba (`controllers._jit`): no mujoco, no I/O, no clock. Must not import `sim` or
`backend`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controllers._jit import KernelRecord, KernelState, jit, jit_inline
from controllers.params import check_number, check_vector

__all__ = [
    "AdmittanceParams",
    "AdmittanceState",
    "admittance_update",
    "init_state",
    "limit_speed",
    "load_params",
    "state_fields",
    "step",
]


@dataclass(frozen=True)
class AdmittanceParams:
    """K1 [0, 1e5] N/m (seed 0, 200, 800); K2 (0, 1e4] N s/m (seed 2); F_g (3,) N, each in [-100, 100]
    (seed F_gy = F_g[2] in {-2, 0, 2}); qdot_max (n,) or scalar rad/s in (0, 50]; jnorm2_min (0, 1] m^2;
    tau_deadband_nm [0, 5] N m: noise floor of ||tau_h|| (0: the seed's law)."""

    K1: float = 800.0
    K2: float = 2.0
    F_g: tuple[float, ...] = (0.0, 0.0, 0.0)
    qdot_max: float | tuple[float, ...] = 2.5
    jnorm2_min: float = 1e-3
    tau_deadband_nm: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "K1", check_number("K1", self.K1))
        object.__setattr__(self, "K2", check_number("K2", self.K2))
        if isinstance(self.F_g, (int, float)):
            raise ValueError(f"F_g = {self.F_g!r} must be 3 numbers (x, y, z) in N")
        object.__setattr__(self, "F_g", tuple(float(v) for v in check_vector("F_g", self.F_g, 3)))
        qm = check_vector("qdot_max", self.qdot_max)
        object.__setattr__(self, "qdot_max", tuple(float(v) for v in qm) if qm.size > 1 else float(qm[0]))
        object.__setattr__(
            self, "jnorm2_min", check_number("jnorm2_min", self.jnorm2_min, 0.0, 1.0, lo_open=True)
        )
        object.__setattr__(self, "tau_deadband_nm", check_number("tau_deadband_nm", self.tau_deadband_nm))

    def check_dof(self, dof: int) -> None:
        """ValueError unless qdot_max has one entry or `dof`."""
        k = 1 if isinstance(self.qdot_max, float) else len(self.qdot_max)
        if k not in (1, dof):
            raise ValueError(f"qdot_max has {k} entries; give one number or one per joint ({dof})")


def state_fields(dof: int) -> list[tuple[Any, ...]]:
    """Parameters in use: K1, K2, jnorm2_min, tau_deadband_nm, f_g (3,) N, qmax (dof,) rad/s. Outputs:
    qdot_d (dof,) rad/s; the parts of it from tau_h, F_g and K1, (dof,) rad/s each (before the speed
    limit); jnorm2 ||J||_F^2 m^2 (floored); deviation_m |X0 - X|."""
    return [
        ("K1", "f8"),
        ("K2", "f8"),
        ("jnorm2_min", "f8"),
        ("tau_deadband_nm", "f8"),
        ("f_g", "f8", (3,)),
        ("qmax", "f8", (dof,)),
        ("qdot_d", "f8", (dof,)),
        ("qdot_from_tau_h", "f8", (dof,)),
        ("qdot_from_F_g", "f8", (dof,)),
        ("qdot_from_K1", "f8", (dof,)),
        ("jnorm2", "f8"),
        ("deviation_m", "f8"),
    ]


class AdmittanceState(KernelState):
    """The fields of `state_fields`; `record` is what the kernel takes. `params`: the parameters loaded."""

    # the fields of `state_fields`, views into `record` (set by KernelState; a scalar field as a (1,) array)
    K1: npt.NDArray[np.float64]
    K2: npt.NDArray[np.float64]
    jnorm2_min: npt.NDArray[np.float64]
    tau_deadband_nm: npt.NDArray[np.float64]
    f_g: npt.NDArray[np.float64]
    qmax: npt.NDArray[np.float64]
    qdot_d: npt.NDArray[np.float64]
    qdot_from_tau_h: npt.NDArray[np.float64]
    qdot_from_F_g: npt.NDArray[np.float64]
    qdot_from_K1: npt.NDArray[np.float64]
    jnorm2: npt.NDArray[np.float64]
    deviation_m: npt.NDArray[np.float64]

    def __init__(self, dof: int, record: npt.NDArray[np.void] | None = None) -> None:
        super().__init__(state_fields(dof), record)
        self.params: AdmittanceParams | None = None


def load_params(params: AdmittanceParams, state: AdmittanceState) -> None:
    """Load parameters into a state (bumpless: the law has no memory)."""
    params.check_dof(state.qmax.shape[0])
    state.K1[0], state.K2[0] = params.K1, params.K2
    state.jnorm2_min[0], state.tau_deadband_nm[0] = params.jnorm2_min, params.tau_deadband_nm
    state.f_g[:] = params.F_g
    state.qmax[:] = params.qdot_max
    state.params = params


def init_state(
    params: AdmittanceParams, dof: int, u0: npt.ArrayLike | None = None, state: AdmittanceState | None = None
) -> AdmittanceState:
    """A state for `dof` joints with `params` loaded. `u0` is not used: the law has no memory. Raises
    ValueError if qdot_max has neither 1 nor dof entries. `state`: load into this one instead."""
    s = AdmittanceState(dof) if state is None else state
    load_params(params, s)
    return s


@jit_inline
def admittance_update(  # pragma: no cover - compiled
    s: KernelRecord,
    tau_h: npt.NDArray[np.float64],
    J: npt.NDArray[np.float64],
    x: npt.NDArray[np.float64],
    x0: npt.NDArray[np.float64],
) -> None:
    """Eq. 29 (corrected) after the noise floor, on the state record s (`state_fields`): tau_h (n,) N m
    filtered interaction torque, J (3, n) m/rad, x, x0 (3,) m."""
    n = tau_h.shape[0]
    # noise floor: radial shrinkage of tau_h by `dead` N m (a lost, non-finite sample counts as zero)
    tn2 = 0.0
    for c in range(n):
        th = tau_h[c]
        if math.isfinite(th):
            tn2 += th * th
    dead = s.tau_deadband_nm
    shrink = 1.0
    if dead > 0.0:
        tn = math.sqrt(tn2)
        shrink = 1.0 - dead / tn if tn > dead else 0.0
    jn2 = 0.0
    for r in range(3):
        for c in range(n):
            jn2 += J[r, c] * J[r, c]
    jn2 = max(jn2, s.jnorm2_min)
    inv = 1.0 / (s.K2 * jn2)
    ex = x0[0] - x[0]
    ey = x0[1] - x[1]
    ez = x0[2] - x[2]
    s.jnorm2 = jn2
    s.deviation_m = math.sqrt(ex * ex + ey * ey + ez * ez)
    f_g = s.f_g
    K1 = s.K1
    for c in range(n):
        th = tau_h[c]
        if not math.isfinite(th):
            th = 0.0
        a = th * shrink * inv
        b = (J[0, c] * f_g[0] + J[1, c] * f_g[1] + J[2, c] * f_g[2]) * inv
        k = K1 * (J[0, c] * ex + J[1, c] * ey + J[2, c] * ez) * inv
        s.qdot_from_tau_h[c] = a
        s.qdot_from_F_g[c] = b
        s.qdot_from_K1[c] = k
        s.qdot_d[c] = a + b + k
    limit_speed(s.qdot_d, s.qmax)


@jit_inline
def limit_speed(  # pragma: no cover - compiled
    qd: npt.NDArray[np.float64], qmax: npt.NDArray[np.float64]
) -> None:
    """Scale qd (n,) in place so that no joint exceeds its qmax (n,): the whole vector by one factor, so the
    hand keeps its direction (clipping joint by joint would turn it off the path). NaN entries become 0."""
    n = qd.shape[0]
    scale = 1.0
    for c in range(n):
        v = qd[c]
        if not math.isfinite(v):
            qd[c] = 0.0
        elif abs(v) > qmax[c]:
            scale = min(scale, qmax[c] / abs(v))
    if scale < 1.0:
        for c in range(n):
            v = qd[c] * scale
            qd[c] = min(max(v, -qmax[c]), qmax[c])  # rounding only


@jit
def _kernel(  # pragma: no cover - compiled
    record: npt.NDArray[np.void],
    tau_h: npt.NDArray[np.float64],
    J: npt.NDArray[np.float64],
    x: npt.NDArray[np.float64],
    x0: npt.NDArray[np.float64],
) -> None:
    admittance_update(record[0], tau_h, J, x, x0)


def step(
    params: AdmittanceParams,
    state: AdmittanceState,
    tau_h: npt.ArrayLike,
    J: npt.ArrayLike,
    x: npt.ArrayLike,
    x0: npt.ArrayLike,
    dt: float = 0.001,
) -> tuple[AdmittanceState, npt.NDArray[np.float64], dict[str, npt.NDArray[np.float64]]]:
    """Eq. 29 (corrected), after the noise floor. tau_h (n,) N m filtered interaction torque, J (3, n) m/rad,
    x, x0 (3,) m -> (state, qdot_d (n,) rad/s, telemetry). New `params` (another object than the state's)
    are loaded first, F_g and qdot_max included. The law has no memory: dt is not used."""
    if state.params is not params:
        load_params(params, state)
    n = state.qdot_d.shape[0]
    if np.shape(tau_h) != (n,) or np.shape(J) != (3, n) or np.shape(x) != (3,) or np.shape(x0) != (3,):
        raise ValueError(
            f"tau_h must have shape ({n},), J (3, {n}), x and x0 (3,); got {np.shape(tau_h)}, "
            f"{np.shape(J)}, {np.shape(x)}, {np.shape(x0)}"
        )
    _kernel(
        state.record,
        np.asarray(tau_h, float),
        np.asarray(J, float),
        np.asarray(x, float),
        np.asarray(x0, float),
    )
    return (
        state,
        state.qdot_d,
        {
            "qdot_d": state.qdot_d,
            "qdot_from_tau_h": state.qdot_from_tau_h,
            "qdot_from_F_g": state.qdot_from_F_g,
            "qdot_from_K1": state.qdot_from_K1,
            "jnorm2": state.jnorm2,
            "deviation_m": state.deviation_m,
        },
    )
