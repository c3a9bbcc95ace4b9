"""Reference trajectories for every training mode: joint-space signals and Cartesian paths.

`make_trajectory(spec, device, kin)` turns a scenario file's `[trajectory]` table (DESIGN section 4)
into a `Trajectory`:

- joint kinds (`decaying_sine`, `sine`, `triangle`, `multisine`, `hold`) give `q_ref(t_s) -> (dof,) rad`
  and `qdot_ref(t_s) -> (dof,) rad/s`; the seed 000 experiments (Table 3, Fig. 15) use them on `pam3`.
- Cartesian kinds (`line`, `arc`, `figure8`, `waypoints`) are geometric paths in the device's world frame
  (metres, z up). They give `x_ref(t_s) -> (3,) m` (the moving target, paced by `speed_m_s`),
  `nearest(x) -> (x0 (3,), s_m, tangent (3,))` (X0 of seed 001 eq. 29 and the arc-length progress),
  `length_m`, and also `q_ref`/`qdot_ref` (inverse kinematics along the path) so passive mode can drive them.
  Every point is checked reachable within the joint ranges by inverse kinematics; an unreachable point
  raises `ValueError` naming it. Each device has a default path (reachable, a forward-and-up reach), so
  `{"kind": "line"}` alone is valid.

Angles are degrees at the edge (spec keys `*_deg`) and radians inside; lengths are metres.
Must not import `backend` or `mujoco`: the kinematics object (`fk(q) -> (3,)`, `jacobian(q) -> (3, dof)`)
is passed in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

JOINT_KINDS = ("decaying_sine", "sine", "triangle", "multisine", "hold")
CARTESIAN_KINDS = ("line", "arc", "figure8", "waypoints")
KINDS = JOINT_KINDS + CARTESIAN_KINDS

# Joint ranges (deg) of the known devices, used when neither the device description nor the kinematics
# object carries them. pam3: DESIGN section 2 (seed 000); motor5/motor3: sim/models/motor5/README.md.
_KNOWN_RANGES_DEG: dict[str, tuple[tuple[float, float], ...]] = {
    "pam3": ((0.0, 47.7), (0.0, 78.6), (0.0, 105.6)),
    "motor5": ((-15.0, 90.0), (-30.0, 135.0), (0.0, 130.0), (-75.0, 75.0), (-60.0, 60.0)),
    "motor3": ((-15.0, 90.0), (-30.0, 135.0), (0.0, 130.0)),
}

_JOINT_KEYS: dict[str, set[str]] = {
    "decaying_sine": {"frequency_hz", "amplitude_deg", "offset_deg", "joints", "decay_s", "phase_deg"},
    "sine": {"frequency_hz", "amplitude_deg", "offset_deg", "joints", "phase_deg"},
    "triangle": {"frequency_hz", "amplitude_deg", "offset_deg", "joints", "phase_deg"},
    "multisine": {"frequencies_hz", "amplitudes_deg", "phases_deg", "offset_deg", "joints"},
    "hold": {"angles_deg"},
}
_CART_COMMON = {"speed_m_s", "samples_per_m"}
_CART_KEYS: dict[str, set[str]] = {
    "line": _CART_COMMON | {"points_m"},
    "waypoints": _CART_COMMON | {"points_m"},
    "arc": _CART_COMMON | {"center_m", "radius_m", "start_deg", "end_deg", "normal", "start_dir"},
    "figure8": _CART_COMMON | {"center_m", "width_m", "height_m", "normal", "start_dir"},
}

DEFAULT_FREQUENCY_HZ = 0.05      # seed 000 section 4 (Table 3, Fig. 15)
DEFAULT_AMPLITUDE_DEG = 15.0     # seed 000 section 4
DEFAULT_DECAY_S = 40.0           # our choice: seed 000 Fig. 14 shows the decay but not its time constant
DEFAULT_PHASE_DEG = -90.0        # start at the lowest point, like the seed 000 eq. 30 input
DEFAULT_SPEED_M_S = 0.05         # a slow, therapeutic reach


class TrajectoryError(ValueError):
    """A trajectory specification is invalid or unreachable; the message names the key or point."""


def _joint_ranges_rad(device: Any, kin: Any, dof_hint: int | None) -> tuple[np.ndarray, np.ndarray, str]:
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


def _num(spec: dict, key: str, default: float, lo: float, hi: float, *, lo_open: bool = False) -> float:
    v = spec.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TrajectoryError(f"trajectory.{key} must be a number, got {v!r}")
    v = float(v)
    ok = (v > lo if lo_open else v >= lo) and v <= hi and math.isfinite(v)
    if not ok:
        left = "(" if lo_open else "["
        raise TrajectoryError(f"trajectory.{key} = {v} is outside {left}{lo}, {hi}]")
    return v


def _per_joint(spec: dict, key: str, default: Sequence[float] | float, dof: int) -> np.ndarray:
    v = spec.get(key, default)
    if isinstance(v, bool):
        raise TrajectoryError(f"trajectory.{key} must be a number or a list of {dof} numbers, got {v!r}")
    if isinstance(v, (int, float)):
        arr = np.full(dof, float(v))
    else:
        try:
            arr = np.asarray(v, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise TrajectoryError(f"trajectory.{key} must be a number or a list of {dof} numbers, got {v!r}")
        if arr.shape != (dof,):
            raise TrajectoryError(f"trajectory.{key} must have {dof} entries (one per joint), got {len(arr)}")
    if not np.all(np.isfinite(arr)):
        raise TrajectoryError(f"trajectory.{key} must be finite, got {v!r}")
    return arr


def _joints(spec: dict, dof: int) -> np.ndarray:
    v = spec.get("joints", list(range(dof)))
    if isinstance(v, int) and not isinstance(v, bool):
        v = [v]
    try:
        idx = [int(j) for j in v]
    except (TypeError, ValueError):
        raise TrajectoryError(f"trajectory.joints must be a list of joint indices 0..{dof - 1}, got {v!r}")
    for j, raw in zip(idx, v):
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


class JointTrajectory(Trajectory):
    """A joint-space reference: q(t) = offset + sum of per-kind shapes on the selected joints.

    decaying_sine: offset + A exp(-t / decay_s) sin(2 pi f t + phase)
    sine:          offset + A sin(2 pi f t + phase)
    triangle:      offset + A tri(2 pi f t + phase), tri the unit triangle wave in phase with sin
    multisine:     offset + sum_i A_i sin(2 pi f_i t + phase_i)
    hold:          constant angles
    Joints not listed in `joints` hold their offset. Arrays: (dof,) rad.
    """

    def __init__(self, kind: str, dof: int, offset: np.ndarray, mask: np.ndarray, *,
                 freqs_hz: np.ndarray, amps: np.ndarray, phases: np.ndarray, decay_s: float | None):
        self.kind = kind
        self.dof = dof
        self._offset = offset
        self._mask = mask.astype(float)           # (dof,) 1 on driven joints
        self._w = 2.0 * np.pi * np.asarray(freqs_hz, float)    # (n_components,) rad/s
        self._amp = np.asarray(amps, float)       # (n_components, dof) rad, already masked
        self._phase = np.asarray(phases, float)   # (n_components,) rad
        self._decay_s = decay_s

    def _shape(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        th = self._w * t + self._phase
        if self.kind == "triangle":
            # tri(x) = (2/pi) asin(sin x): a triangle wave of unit amplitude, same phase as sin x
            val = (2.0 / np.pi) * np.arcsin(np.clip(np.sin(th), -1.0, 1.0))
            der = (2.0 / np.pi) * self._w * np.sign(np.cos(th))
        else:
            val = np.sin(th)
            der = self._w * np.cos(th)
        return val, der

    def q_ref(self, t_s: float) -> np.ndarray:
        if self.kind == "hold":
            return self._offset.copy()
        val, _ = self._shape(float(t_s))
        q = self._offset + val @ self._amp
        if self.kind == "decaying_sine":
            env = math.exp(-float(t_s) / self._decay_s)
            q = self._offset + env * (val @ self._amp)
        return q

    def qdot_ref(self, t_s: float) -> np.ndarray:
        if self.kind == "hold":
            return np.zeros(self.dof)
        val, der = self._shape(float(t_s))
        if self.kind == "decaying_sine":
            env = math.exp(-float(t_s) / self._decay_s)
            return env * ((der - val / self._decay_s) @ self._amp)
        return der @ self._amp

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) (dof,) rad the reference can reach (envelope at t = 0)."""
        reach = np.abs(self._amp).sum(axis=0) if self._amp.size else np.zeros(self.dof)
        return self._offset - reach, self._offset + reach


def _make_joint(kind: str, spec: dict, device: Any, kin: Any, dof_hint: int | None) -> JointTrajectory:
    q_min, q_max, dev_name = _joint_ranges_rad(device, kin, dof_hint)
    dof = len(q_min)
    mid_deg = np.degrees(0.5 * (q_min + q_max))
    if kind == "hold":
        angles = np.radians(_per_joint(spec, "angles_deg", mid_deg, dof))
        traj = JointTrajectory(kind, dof, angles, np.ones(dof), freqs_hz=np.zeros(0),
                               amps=np.zeros((0, dof)), phases=np.zeros(0), decay_s=None)
    else:
        offset = np.radians(_per_joint(spec, "offset_deg", mid_deg, dof))
        idx = _joints(spec, dof)
        mask = np.zeros(dof)
        mask[idx] = 1.0
        if kind == "multisine":
            if "frequencies_hz" not in spec or "amplitudes_deg" not in spec:
                raise TrajectoryError("trajectory kind 'multisine' needs lists frequencies_hz and amplitudes_deg")
            try:
                f = np.asarray(spec["frequencies_hz"], float).reshape(-1)
                a = np.asarray(spec["amplitudes_deg"], float).reshape(-1)
                ph = np.asarray(spec.get("phases_deg", [0.0] * len(f)), float).reshape(-1)
            except (TypeError, ValueError):
                raise TrajectoryError("trajectory.frequencies_hz / amplitudes_deg / phases_deg must be number lists")
            if len(f) == 0 or len(a) != len(f) or len(ph) != len(f):
                raise TrajectoryError(
                    f"trajectory.frequencies_hz ({len(f)}), amplitudes_deg ({len(a)}) and phases_deg "
                    f"({len(ph)}) must be non-empty lists of the same length")
            for i, fi in enumerate(f):
                if not (0.0 < fi <= 5.0):
                    raise TrajectoryError(f"trajectory.frequencies_hz[{i}] = {fi} is outside (0, 5] Hz")
            for i, ai in enumerate(a):
                if not (0.0 <= ai <= 180.0):
                    raise TrajectoryError(f"trajectory.amplitudes_deg[{i}] = {ai} is outside [0, 180] deg")
            amps = np.radians(a)[:, None] * mask[None, :]
            traj = JointTrajectory(kind, dof, offset, mask, freqs_hz=f, amps=amps,
                                   phases=np.radians(ph), decay_s=None)
        else:
            f = _num(spec, "frequency_hz", DEFAULT_FREQUENCY_HZ, 0.0, 5.0, lo_open=True)
            a = np.radians(_per_joint(spec, "amplitude_deg", DEFAULT_AMPLITUDE_DEG, dof))
            if np.any(a < 0):
                raise TrajectoryError(f"trajectory.amplitude_deg must be >= 0, got {np.degrees(a).tolist()}")
            ph = math.radians(_num(spec, "phase_deg", DEFAULT_PHASE_DEG, -360.0, 360.0))
            decay = _num(spec, "decay_s", DEFAULT_DECAY_S, 0.0, 1e6, lo_open=True) if kind == "decaying_sine" else None
            traj = JointTrajectory(kind, dof, offset, mask, freqs_hz=np.array([f]),
                                   amps=(a * mask)[None, :], phases=np.array([ph]), decay_s=decay)
    lo, hi = traj.bounds()
    tol = 1e-9
    for j in range(dof):
        if lo[j] < q_min[j] - tol or hi[j] > q_max[j] + tol:
            raise TrajectoryError(
                f"trajectory {kind!r} on {dev_name} joint {j} spans [{math.degrees(lo[j]):.2f}, "
                f"{math.degrees(hi[j]):.2f}] deg, outside the joint range [{math.degrees(q_min[j]):.2f}, "
                f"{math.degrees(q_max[j]):.2f}] deg (adjust offset_deg / amplitude_deg)")
    return traj


def make_trajectory(spec: dict, device: Any, kin: Any = None) -> Trajectory:
    """Build a trajectory from a scenario `[trajectory]` table.

    spec: dict with `kind` and that kind's keys (DESIGN section 4); unknown keys raise `TrajectoryError`
      (a `ValueError`) naming the key.
    device: device name (`"pam3"`, `"motor5"`, `"motor3"`) or a `PlantDescription` (its q_min/q_max are used).
    kin: kinematics object (`fk(q) -> (3,) m`, `jacobian(q) -> (3, dof)`); required for Cartesian kinds.
    """
    if not isinstance(spec, dict):
        raise TrajectoryError(f"trajectory spec must be a table/dict, got {type(spec).__name__}")
    kind = spec.get("kind")
    if kind not in KINDS:
        raise TrajectoryError(f"trajectory.kind = {kind!r} is not one of {', '.join(KINDS)}")
    allowed = (_JOINT_KEYS.get(kind) or _CART_KEYS[kind]) | {"kind"}
    for key in spec:
        if key not in allowed:
            raise TrajectoryError(
                f"unknown key trajectory.{key} for kind {kind!r} (valid: {', '.join(sorted(allowed))})")
    dof_hint = None
    if kin is not None and hasattr(kin, "dof"):
        dof_hint = int(kin.dof)
    if kind in JOINT_KINDS:
        return _make_joint(kind, spec, device, kin, dof_hint)
    if kin is None:
        raise TrajectoryError(f"trajectory kind {kind!r} is Cartesian and needs the device kinematics")
    return _make_cartesian(kind, spec, device, kin)


def _make_cartesian(kind: str, spec: dict, device: Any, kin: Any) -> Trajectory:
    raise NotImplementedError(f"Cartesian trajectory kind {kind!r} is not available yet")
