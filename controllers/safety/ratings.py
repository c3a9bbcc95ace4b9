"""Rated interaction torque of each device: above it the supervisor pauses (`interaction_limit`).

Part of `controllers.safety` (its docstring lists the guards). Numpy and numba only: no MuJoCo, no I/O, no
clock. Must not import `sim` or `backend`.
"""

from __future__ import annotations

from typing import Any, TypedDict

import numpy as np
import numpy.typing as npt


# ------------------------------------------------------------------------------ rated interaction torque
# Per joint, the interaction torque |tau_h| (the patient's torque on the robot, N m) the device is rated for:
# above it for longer than INTERACTION_WINDOW_S the supervisor pauses to its safe state (`interaction_limit`).
# Derivation in sim/models/<device>/README.md ("Rated interaction torque"):
# - motor devices: half of what the drive has left over the heaviest design arm's weight, 0.5 (tau_max -
#   G_110kg), G the largest gravity torque over the joint range with a 110 kg patient; rounded down to 0.5 N m
#   (motor5/motor3 drives 40 / 40 / 25 / 6 / 6 N m, G 23.8 / 23.5 / 6.2 / 0.7 / 0.7 N m). The other half is
#   the margin with which the safe state's hold still stops an arm whose patient pushes on past the rating.
# - PAM devices: half the muscle's joint torque at 0.6 MPa at mid-range (pam3 34.7 / 18.2 / 6.8 N m), rounded
#   down; the safe state lowers the arm with gravity, a push down only helps it, the muscles are the bound.
# The tuples are for the nominal drives (`nominal_u_abs`, the torque limits); a motor device whose torque
# limits are lower (a `torque_limit_scale` robustness run) gets its rating scaled down alike. A device
# stating its own (`desc.extra["interaction_torque_max_nm"]`) is taken at its word. An unknown motor device
# gets INTERACTION_FRACTION_UNKNOWN of its torque limits; an unknown valve device none (no torque known: the
# guard is off unless the session sets the limit).
class DeviceRating(TypedDict):
    """A row of RATED_INTERACTION_TORQUE_NM: the rating per joint, N m, and the drives' torque limits it
    was derived for (None: not scaled with the limits)."""

    rated_nm: tuple[float, ...]
    nominal_u_abs: tuple[float, ...] | None


RATED_INTERACTION_TORQUE_NM: dict[str, DeviceRating] = {
    "motor5": {"rated_nm": (8.0, 8.0, 9.0, 2.5, 2.5), "nominal_u_abs": (40.0, 40.0, 25.0, 6.0, 6.0)},
    "motor3": {"rated_nm": (8.0, 8.0, 9.0), "nominal_u_abs": (40.0, 40.0, 25.0)},
    "pam3": {"rated_nm": (17.0, 9.0, 3.0), "nominal_u_abs": None},
}
INTERACTION_FRACTION_UNKNOWN = 0.2
# Over the rating for this long (consecutive periods) trips the guard: short enough to stop a runaway before
# the arm gets far (the active chain follows the patient at up to the soft speed limit), long enough that a
# knock or a one-period sensor spike does not pause the session.
INTERACTION_WINDOW_S = 0.05
# tau_h is low-passed before the comparison, y += a (tau_h - y) with a = dt / (tau + dt): the seed 001 eq. 33
# filter's sigma = 0.05 at 1 kHz (tau 19 ms), the same smoothing the active chain applies to it.
INTERACTION_FILTER_TAU_S = 0.019


def rated_interaction_torque_nm(desc: Any) -> npt.NDArray[np.float64] | None:
    """(dof,) N m the device is rated for (see RATED_INTERACTION_TORQUE_NM), or None when nothing is known."""
    dof = int(desc.dof)
    extra = getattr(desc, "extra", None) or {}
    own = extra.get("interaction_torque_max_nm")
    if own is not None:
        r = np.asarray(own, float).reshape(dof)
        if np.all(np.isfinite(r)) and np.all(r > 0):
            return r
        raise ValueError(
            f"plant description interaction_torque_max_nm must be positive numbers, got {r.tolist()}"
        )
    u_abs = np.minimum(np.abs(np.asarray(desc.u_min, float)), np.abs(np.asarray(desc.u_max, float))).reshape(
        dof
    )
    device = getattr(desc, "device", None)
    row = RATED_INTERACTION_TORQUE_NM.get(device) if isinstance(device, str) else None  # the keys are names
    if row is not None and len(row["rated_nm"]) == dof:
        r = np.asarray(row["rated_nm"], float)
        if row["nominal_u_abs"] is not None and desc.actuator_kind == "motor_torque":
            r = r * np.minimum(1.0, u_abs / np.asarray(row["nominal_u_abs"], float))
        return r
    if desc.actuator_kind == "motor_torque" and np.all(u_abs > 0):
        unknown: npt.NDArray[np.float64] = INTERACTION_FRACTION_UNKNOWN * u_abs
        return unknown
    return None
