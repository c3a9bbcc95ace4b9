"""Model-free adaptive filter of the interaction torque (seed 001 eq. 31-33).

The patient's torque signal y_s(k) is modelled as y_s(k) = y_s(k-1) + d(k) (eq. 31); minimising
||y_s(k) - y_s(k-1) - d(k)||^2 + ||d(k) - d_hat(k-1)||^2 (eq. 32) gives the recursion (eq. 33)

    d_hat(k) = d_hat(k-1) + sigma (y_s(k) - y_s(k-1) - d_hat(k-1))
    y_f(k)   = y_f(k-1) + d_hat(k)

A lost (non-finite) sample holds the signal; a channel whose state is not valid (the filter was started on a
lost sample) outputs 0 until its next valid sample and starts there.

sigma in (0, 1] sets the smoothing (smaller is smoother; seed 001 3.2 uses 0.05). From rest
(y_s(-1) = y_f(-1) = d_hat(-1) = 0) eq. 33 equals the first-order low-pass
y_f(k) = (1 - sigma) y_f(k-1) + sigma y_s(k) (both recursions obey the same difference equation), which the
tests check.

    state = init_state(params, dof, u0=None)        # u0: the signal value to start settled on (bumpless)
    state, y_f, telemetry = step(params, state, y_s, dt)

`step` updates `state` in place (no allocation) and returns it; `y_f` is the state's field (copy it to
keep it). Equations:

| seed 001 | what | here |
|---|---|---|
| eq. 31 | signal model y_s(k) = y_s(k-1) + d(k) | (derivation) |
| eq. 32 | criterion J(d(k)) | (derivation) |
| eq. 33 | d_hat and y_f recursion | `filter_update`, `step` |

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
from controllers.params import check_number

__all__ = ["MfaFilterParams", "MfaFilterState", "filter_update", "init_state", "state_fields", "step"]


@dataclass(frozen=True)
class MfaFilterParams:
    """sigma: step factor in (0, 1] (dimensionless); seed 001: 0.05."""

    sigma: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", check_number("sigma", self.sigma))


def state_fields(dof: int) -> list[tuple[Any, ...]]:
    """sigma (the parameter in use); d_hat, y_prev (the last raw sample), y_f (the output): (dof,) each, in
    the signal's unit (N m)."""
    return [("sigma", "f8"), ("d_hat", "f8", (dof,)), ("y_prev", "f8", (dof,)), ("y_f", "f8", (dof,))]


class MfaFilterState(KernelState):
    """sigma, d_hat, y_prev, y_f (see `state_fields`); `record` is what the kernel takes. `params`: the
    parameters loaded."""

    # the fields of `state_fields`, views into `record` (set by KernelState; a scalar field as a (1,) array)
    sigma: npt.NDArray[np.float64]
    d_hat: npt.NDArray[np.float64]
    y_prev: npt.NDArray[np.float64]
    y_f: npt.NDArray[np.float64]

    def __init__(self, dof: int, record: npt.NDArray[np.void] | None = None) -> None:
        super().__init__(state_fields(dof), record)
        self.params: MfaFilterParams | None = None


def init_state(
    params: MfaFilterParams, dof: int, u0: npt.ArrayLike | None = None, state: MfaFilterState | None = None
) -> MfaFilterState:
    """From rest (zeros), or settled on the signal value u0 (dof,) for a bumpless start (a non-finite entry
    of u0 starts that channel on its first valid sample instead). `state`: reinitialise this one in place."""
    s = MfaFilterState(dof) if state is None else state
    s.sigma[0] = params.sigma
    s.params = params
    s.d_hat[:] = 0.0
    s.y_prev[:] = 0.0 if u0 is None else u0
    s.y_f[:] = s.y_prev
    return s


@jit_inline
def filter_update(s: KernelRecord, y_s: npt.NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """One sample of eq. 33 on the state record s (`state_fields`) for the raw signal y_s (dof,)."""
    sigma = s.sigma
    d_hat = s.d_hat
    y_prev = s.y_prev
    y_f = s.y_f
    for i in range(y_s.shape[0]):
        x = y_s[i]
        if not math.isfinite(x):  # a lost sample: hold the signal (no change)
            x = y_prev[i]
        if not (math.isfinite(y_prev[i]) and math.isfinite(y_f[i]) and math.isfinite(d_hat[i])):
            # the state was never valid (started on a lost sample): start the channel on this one, or, if
            # this one is lost too, output 0 and wait for the next valid sample
            if not math.isfinite(x):
                y_prev[i] = math.nan
                y_f[i] = 0.0
                d_hat[i] = 0.0
                continue
            y_prev[i] = x
            y_f[i] = x
            d_hat[i] = 0.0
        d = d_hat[i] + sigma * (x - y_prev[i] - d_hat[i])
        d_hat[i] = d
        y_f[i] += d
        y_prev[i] = x


@jit
def _kernel(  # pragma: no cover - compiled
    record: npt.NDArray[np.void], y_s: npt.NDArray[np.float64]
) -> None:
    filter_update(record[0], y_s)


def step(
    params: MfaFilterParams, state: MfaFilterState, y_s: npt.ArrayLike, dt: float = 0.001
) -> tuple[MfaFilterState, npt.NDArray[np.float64], dict[str, npt.NDArray[np.float64]]]:
    """One sample of eq. 33 (the law is per sample: dt is not used). y_s: (dof,) raw signal (N m).
    Returns (state, y_f (dof,), telemetry). New `params` (another object than the state's) are loaded first."""
    if state.params is not params:
        state.sigma[0] = params.sigma
        state.params = params
    n = state.y_f.shape[0]
    ys = y_s if isinstance(y_s, np.ndarray) and y_s.dtype == np.float64 else np.asarray(y_s, dtype=float)
    if ys.shape != (n,):
        raise ValueError(f"y_s must have shape ({n},), got {ys.shape}")
    _kernel(state.record, ys)
    return state, state.y_f, {"tau_h_filtered": state.y_f, "d_hat": state.d_hat}
