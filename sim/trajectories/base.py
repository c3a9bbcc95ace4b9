"""What every reference shares: the base class, the error that names a bad key, the joint ranges a reference
is checked against, and the checks of a `[trajectory]` table's numbers.

Numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

# Joint ranges (deg) of the known devices, used when neither the device description nor the kinematics
# object carries them. pam3: DESIGN section 2 (seed 000); motor5/motor3: sim/models/motor5/README.md.
_KNOWN_RANGES_DEG: dict[str, tuple[tuple[float, float], ...]] = {
    "pam3": ((0.0, 47.7), (0.0, 78.6), (0.0, 105.6)),
    "motor5": ((-15.0, 90.0), (-30.0, 135.0), (0.0, 130.0), (-75.0, 75.0), (-60.0, 60.0)),
    "motor3": ((-15.0, 90.0), (-30.0, 135.0), (0.0, 130.0)),
}


class TrajectoryError(ValueError):
    """A trajectory specification is invalid or unreachable; the message names the key or point."""


def joint_ranges_rad(device: Any, kin: Any, dof_hint: int | None) -> tuple[np.ndarray, np.ndarray, str]:
    """(q_min, q_max, device_name) from a PlantDescription, the kinematics object, or the known table."""
    name = device if isinstance(device, str) else getattr(device, "device", None)
    for src in (device, kin):
        qmin = getattr(src, "q_min", None)
        qmax = getattr(src, "q_max", None)
        if qmin is not None and qmax is not None and not isinstance(src, str):
            return np.asarray(qmin, float).copy(), np.asarray(qmax, float).copy(), str(name or "device")
    if isinstance(name, str) and name in _KNOWN_RANGES_DEG:
        r = np.radians(np.asarray(_KNOWN_RANGES_DEG[name], float))
        return r[:, 0].copy(), r[:, 1].copy(), name
    if dof_hint is not None:
        return np.full(dof_hint, -np.pi), np.full(dof_hint, np.pi), str(name or "device")
    raise TrajectoryError(
        f"unknown device {name!r}: pass a PlantDescription or a kinematics object with q_min/q_max "
        f"(known devices: {', '.join(sorted(_KNOWN_RANGES_DEG))})"
    )


def number(spec: dict, key: str, default: float, lo: float, hi: float, *, lo_open: bool = False) -> float:
    v = spec.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TrajectoryError(f"trajectory.{key} must be a number, got {v!r}")
    v = float(v)
    ok = (v > lo if lo_open else v >= lo) and v <= hi and math.isfinite(v)
    if not ok:
        left = "(" if lo_open else "["
        raise TrajectoryError(f"trajectory.{key} = {v} is outside {left}{lo}, {hi}]")
    return v


def per_joint(spec: dict, key: str, default: Sequence[float] | float, dof: int) -> np.ndarray:
    v = spec.get(key, default)
    if isinstance(v, bool):
        raise TrajectoryError(f"trajectory.{key} must be a number or a list of {dof} numbers, got {v!r}")
    if isinstance(v, (int, float)):
        arr = np.full(dof, float(v))
    else:
        try:
            arr = np.asarray(v, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise TrajectoryError(
                f"trajectory.{key} must be a number or a list of {dof} numbers, got {v!r}"
            ) from None
        if arr.shape != (dof,):
            raise TrajectoryError(f"trajectory.{key} must have {dof} entries (one per joint), got {len(arr)}")
    if not np.all(np.isfinite(arr)):
        raise TrajectoryError(f"trajectory.{key} must be finite, got {v!r}")
    return arr


def joint_indices(spec: dict, dof: int) -> np.ndarray:
    v = spec.get("joints", list(range(dof)))
    if isinstance(v, int) and not isinstance(v, bool):
        v = [v]
    try:
        idx = [int(j) for j in v]
    except (TypeError, ValueError):
        raise TrajectoryError(
            f"trajectory.joints must be a list of joint indices 0..{dof - 1}, got {v!r}"
        ) from None
    for j, raw in zip(idx, v, strict=True):
        if isinstance(raw, bool) or j != raw or not 0 <= j < dof:
            raise TrajectoryError(f"trajectory.joints entry {raw!r} is outside 0..{dof - 1}")
    if len(set(idx)) != len(idx):
        raise TrajectoryError(f"trajectory.joints has repeated indices: {v!r}")
    return np.asarray(sorted(idx), dtype=int)


class Trajectory:
    """Base class. Joint kinds implement q_ref/qdot_ref; Cartesian kinds add x_ref/nearest/length_m."""

    kind: str
    dof: int
    cartesian: bool = False

    def q_ref(self, t_s: float) -> np.ndarray:  # (dof,) rad
        raise NotImplementedError

    def qdot_ref(self, t_s: float) -> np.ndarray:  # (dof,) rad/s
        raise NotImplementedError

    def q_start(self) -> np.ndarray:
        """(dof,) rad: where the reference starts (a sensible reset pose)."""
        return self.q_ref(0.0)
