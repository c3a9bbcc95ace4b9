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
from collections.abc import Sequence
from typing import Any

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


try:  # compiled when numba is there (the references are evaluated every control step)
    from numba import njit as _njit0

    def _jit0(f):
        return _njit0(cache=True, nogil=True)(f)
except ImportError:  # pragma: no cover
    def _jit0(f):
        return f


@_jit0
def _joint_ref_kernel(kind, w, phase, amp, offset, decay_s, t, q_out, qd_out):  # pragma: no cover - compiled
    """kind 0 sum of sines, 1 decaying sine, 2 triangle, 3 hold; amp (n_comp, dof) rad; writes q, qdot."""
    n = offset.shape[0]
    for j in range(n):
        q_out[j] = offset[j]
        qd_out[j] = 0.0
    if kind == 3:
        return
    env = 1.0
    denv = 0.0
    if kind == 1:
        env = math.exp(-t / decay_s)
        denv = -env / decay_s
    for c in range(w.shape[0]):
        th = w[c] * t + phase[c]
        if kind == 2:
            sn = math.sin(th)
            if sn > 1.0:
                sn = 1.0
            elif sn < -1.0:
                sn = -1.0
            val = (2.0 / math.pi) * math.asin(sn)
            cs = math.cos(th)
            der = (2.0 / math.pi) * w[c] * (1.0 if cs > 0 else (-1.0 if cs < 0 else 0.0))
        else:
            val = math.sin(th)
            der = w[c] * math.cos(th)
        for j in range(n):
            a = amp[c, j]
            q_out[j] += env * val * a
            qd_out[j] += (env * der + denv * val) * a


# One cache guard for every fused kernel (controllers._jit is pure Python and numba, nothing else).
from controllers._jit import cache_dir, drop_stale_cache  # noqa: E402,F401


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

        self._kcode = {"decaying_sine": 1, "sine": 0, "triangle": 2, "multisine": 0, "hold": 3}[kind]
        self._amp_c = np.ascontiguousarray(self._amp)
        self._out_q = np.zeros(dof)
        self._out_qd = np.zeros(dof)
        self._decay = float(decay_s) if decay_s else 0.0
        _joint_ref_kernel(self._kcode, self._w, self._phase, self._amp_c, self._offset, self._decay, 0.0,
                          self._out_q, self._out_qd)     # compile now

    def q_ref(self, t_s: float) -> np.ndarray:
        _joint_ref_kernel(self._kcode, self._w, self._phase, self._amp_c, self._offset, self._decay, float(t_s),
                          self._out_q, self._out_qd)
        return self._out_q.copy()

    def qdot_ref(self, t_s: float) -> np.ndarray:
        _joint_ref_kernel(self._kcode, self._w, self._phase, self._amp_c, self._offset, self._decay, float(t_s),
                          self._out_q, self._out_qd)
        return self._out_qd.copy()

    def ref_into(self, t_s: float, q_out: np.ndarray, qdot_out: np.ndarray) -> None:
        """Allocation-free q_ref and qdot_ref (dof,) at t_s."""
        _joint_ref_kernel(self._kcode, self._w, self._phase, self._amp_c, self._offset, self._decay, float(t_s),
                          q_out, qdot_out)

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


# ----------------------------------------------------------------------------------------------------------
# Cartesian paths
# ----------------------------------------------------------------------------------------------------------

try:  # the nearest-point query runs every control step; compiled when numba is there
    from numba import njit as _njit

    def _jit(f):
        return _njit(cache=True, nogil=True)(f)
except ImportError:  # pragma: no cover
    def _jit(f):
        return f


@_jit
def _segment_d2(P, i, x):  # pragma: no cover - compiled
    """Squared distance from x to segment i of P and the clamped parameter u of the nearest point on it."""
    ax = P[i, 0]
    ay = P[i, 1]
    az = P[i, 2]
    dx = P[i + 1, 0] - ax
    dy = P[i + 1, 1] - ay
    dz = P[i + 1, 2] - az
    L2 = dx * dx + dy * dy + dz * dz
    u = 0.0
    if L2 > 0.0:
        u = ((x[0] - ax) * dx + (x[1] - ay) * dy + (x[2] - az) * dz) / L2
        if u < 0.0:
            u = 0.0
        elif u > 1.0:
            u = 1.0
    ex = ax + u * dx - x[0]
    ey = ay + u * dy - x[1]
    ez = az + u * dz - x[2]
    return ex * ex + ey * ey + ez * ez, u


@_jit
def _polyline_point(P, S, i, bu, x0_out, t_out):  # pragma: no cover - compiled
    """Write the point at parameter bu of segment i and the segment's unit tangent; return its arc length."""
    dx = P[i + 1, 0] - P[i, 0]
    dy = P[i + 1, 1] - P[i, 1]
    dz = P[i + 1, 2] - P[i, 2]
    L = math.sqrt(dx * dx + dy * dy + dz * dz)
    x0_out[0] = P[i, 0] + bu * dx
    x0_out[1] = P[i, 1] + bu * dy
    x0_out[2] = P[i, 2] + bu * dz
    if L > 0.0:
        t_out[0] = dx / L
        t_out[1] = dy / L
        t_out[2] = dz / L
    return S[i] + bu * (S[i + 1] - S[i])


@_jit
def _nearest_polyline(P, S, x, x0_out, t_out):  # pragma: no cover - compiled
    """Nearest point of the polyline P (n, 3) (cumulative arc length S (n,)) to x (3,).

    Writes x0_out (3,) and the unit tangent t_out (3,); returns the arc length s of x0 (m).
    """
    _, bi, bu = _scan_segments(P, x, 0, P.shape[0] - 1, 1e300, 0, 0.0)
    return _polyline_point(P, S, bi, bu, x0_out, t_out)


@_jit
def _scan_segments(P, x, i0, i1, best, bi, bu):  # pragma: no cover - compiled
    """Segments i0..i1-1 of P against the best so far (squared distance, segment, parameter): the first
    segment at a strictly smaller squared distance from x replaces it. Returns (best, bi, bu)."""
    for i in range(i0, i1):
        d2, u = _segment_d2(P, i, x)
        if d2 < best:
            best = d2
            bi = i
            bu = u
    return best, bi, bu


SPHERE_CHUNK = 8     # segments per bounding sphere of the pruned nearest-point query


def polyline_spheres(P: np.ndarray, chunk: int = SPHERE_CHUNK) -> np.ndarray:
    """Bounding spheres of the polyline P (n, 3) in runs of `chunk` segments, for `_nearest_polyline_b`:
    (n_chunks, 6) rows of centre x, y, z (m), radius (m, inflated by 1e-9 against rounding), first segment,
    end segment (exclusive)."""
    P = np.asarray(P, float)
    nseg = max(P.shape[0] - 1, 0)
    rows = []
    for i0 in range(0, nseg, chunk):
        i1 = min(i0 + chunk, nseg)
        pts = P[i0:i1 + 1]
        c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        r = float(np.sqrt(((pts - c) ** 2).sum(axis=1)).max()) + 1e-9
        rows.append([c[0], c[1], c[2], r, float(i0), float(i1)])
    return np.ascontiguousarray(np.array(rows, float).reshape(-1, 6))


@_jit
def _sphere_gap(B, c, x):  # pragma: no cover - compiled
    """Distance from x to the surface of bounding sphere c of B (negative inside it)."""
    ex = x[0] - B[c, 0]
    ey = x[1] - B[c, 1]
    ez = x[2] - B[c, 2]
    return math.sqrt(ex * ex + ey * ey + ez * ez) - B[c, 3]


@_jit
def _nearest_polyline_b(P, S, B, x, x0_out, t_out):  # pragma: no cover - compiled
    """`_nearest_polyline` with the bounding spheres B of `polyline_spheres`: the same answer (the first
    segment at the least distance, the same arithmetic), but runs of segments whose sphere is farther than
    the best distance found so far are skipped. Segments lie inside their run's sphere, so a skipped run
    holds no segment at or below that distance."""
    nc = B.shape[0]
    if nc == 0:
        return _nearest_polyline(P, S, x, x0_out, t_out)
    # an upper bound on the least squared distance: the run whose sphere is nearest
    bc = 0
    blb = 1e300
    for c in range(nc):
        d = _sphere_gap(B, c, x)
        if d < blb:
            blb = d
            bc = c
    ub, _, _ = _scan_segments(P, x, int(B[bc, 4]), int(B[bc, 5]), 1e300, 0, 0.0)
    best = 1e300
    bi = 0
    bu = 0.0
    for c in range(nc):
        d = _sphere_gap(B, c, x)
        if d > 0.0 and d * d > ub:
            continue
        best, bi, bu = _scan_segments(P, x, int(B[c, 4]), int(B[c, 5]), best, bi, bu)
    return _polyline_point(P, S, bi, bu, x0_out, t_out)


def _vec3(spec: dict, key: str, default) -> np.ndarray:
    v = spec.get(key, default)
    try:
        arr = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise TrajectoryError(f"trajectory.{key} must be a list of 3 numbers (m), got {v!r}")
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise TrajectoryError(f"trajectory.{key} must be a list of 3 finite numbers, got {v!r}")
    return arr


def _points(spec: dict, key: str, default, min_n: int, max_n: int | None = None) -> np.ndarray:
    v = spec.get(key, default)
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError(f"trajectory.{key} must be a list of [x, y, z] points (m), got {v!r}")
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)):
        raise TrajectoryError(f"trajectory.{key} must be a list of [x, y, z] points (m), got {v!r}")
    n = arr.shape[0]
    if n < min_n or (max_n is not None and n > max_n):
        want = f"exactly {min_n}" if max_n == min_n else f"at least {min_n}"
        raise TrajectoryError(f"trajectory.{key} needs {want} points, got {n}")
    for i in range(n - 1):
        if np.linalg.norm(arr[i + 1] - arr[i]) < 1e-6:
            raise TrajectoryError(f"trajectory.{key}[{i}] and [{i + 1}] are the same point {arr[i].tolist()}")
    return arr


# Default reach per device: two joint poses (deg) whose hand points are the start and end of the default
# path: a forward-and-up reach well inside the joint ranges. Other devices use fractions of their range.
_DEFAULT_POSES_DEG: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "motor5": ((20.0, 15.0, 70.0, 0.0, 0.0), (20.0, 70.0, 45.0, 0.0, 0.0)),
    "motor3": ((20.0, 15.0, 70.0), (20.0, 70.0, 45.0)),
}
_DEFAULT_FRACTIONS = ((0.25, 0.15, 0.55), (0.25, 0.75, 0.35))   # of each joint's range (pam3 and others)


def _default_poses(name: str, q_min: np.ndarray, q_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if name in _DEFAULT_POSES_DEG and len(_DEFAULT_POSES_DEG[name][0]) == len(q_min):
        a, b = _DEFAULT_POSES_DEG[name]
        return np.radians(a), np.radians(b)
    fa, fb = (np.resize(np.asarray(f), len(q_min)) for f in _DEFAULT_FRACTIONS)
    return q_min + fa * (q_max - q_min), q_min + fb * (q_max - q_min)


_VIA_POSES_DEG = {"motor5": (20.0, 50.0, 60.0, 0.0, 0.0), "motor3": (20.0, 50.0, 60.0)}


def _via_pose(name: str, qa: np.ndarray, qb: np.ndarray, q_min: np.ndarray, q_max: np.ndarray) -> np.ndarray:
    if name in _VIA_POSES_DEG and len(_VIA_POSES_DEG[name]) == len(qa):
        return np.radians(_VIA_POSES_DEG[name])
    qv = 0.5 * (qa + qb)
    qv[min(2, len(qv) - 1)] += math.radians(10.0)
    return np.clip(qv, q_min, q_max)


class _IK:
    """Damped least-squares position IK, projected onto the joint ranges (construction time only)."""

    def __init__(self, kin: Any, q_min: np.ndarray, q_max: np.ndarray):
        self.kin = kin
        self.q_min = q_min
        self.q_max = q_max
        # stay a hair inside the range so that the reference never sits on a hard stop
        self.margin = np.minimum(np.radians(0.5), 0.01 * (q_max - q_min))

    def solve(self, x_target: np.ndarray, q0: np.ndarray, iters: int = 60, tol_m: float = 1e-4):
        lo, hi = self.q_min + self.margin, self.q_max - self.margin
        q = np.clip(np.asarray(q0, float).copy(), lo, hi)
        err = np.inf
        lam2 = 1e-4
        for _ in range(iters):
            x = np.asarray(self.kin.fk(q), float)
            e = x_target - x
            err = float(np.linalg.norm(e))
            if err < tol_m:
                break
            J = np.asarray(self.kin.jacobian(q), float)
            dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(3), e)
            step = float(np.max(np.abs(dq)))
            if step > 0.2:
                dq *= 0.2 / step
            q = np.clip(q + dq, lo, hi)
        return q, err


def _solve_start(ik: _IK, x: np.ndarray, seeds: list[np.ndarray]) -> tuple[np.ndarray, float]:
    best_q, best_e = seeds[0], np.inf
    for s in seeds:
        q, e = ik.solve(x, s, iters=150)
        if e < best_e:
            best_q, best_e = q, e
        if e < 1e-4:
            break
    return best_q, best_e


class CartesianPath(Trajectory):
    """A geometric reference path in the device's world frame, sampled densely and checked reachable.

    samples: P (n, 3) m with cumulative arc length S (n,) m and the IK solution Q (n, dof) rad at each
    sample. `x_ref(t)` paces the target along the path at `speed_m_s` (open paths go back and forth with a
    cosine speed profile, mean speed = speed_m_s; closed paths loop at constant speed).
    """

    cartesian = True

    def __init__(self, kind: str, P: np.ndarray, Q: np.ndarray, speed_m_s: float, closed: bool):
        self.kind = kind
        self.P = np.ascontiguousarray(P, float)
        seg = np.linalg.norm(np.diff(self.P, axis=0), axis=1)
        self.S = np.ascontiguousarray(np.r_[0.0, np.cumsum(seg)])
        self.B = polyline_spheres(self.P)         # for the pruned nearest-point query
        self.Q = np.ascontiguousarray(Q, float)
        self.dof = Q.shape[1]
        self.length_m = float(self.S[-1])
        self.speed_m_s = float(speed_m_s)
        self.closed = bool(closed)
        self._x0 = np.zeros(3)
        self._t = np.zeros(3)
        self._xq = np.zeros(3)
        self.nearest(self.P[0])        # compile now, not in the loop

    # -- geometry --------------------------------------------------------------------------------------
    def nearest_into(self, x: np.ndarray, x0_out: np.ndarray, tangent_out: np.ndarray) -> float:
        """Allocation-free nearest-point query: writes X0 (3,) m and the unit tangent (3,); returns s (m)."""
        return _nearest_polyline_b(self.P, self.S, self.B, x, x0_out, tangent_out)

    def nearest(self, x) -> tuple[np.ndarray, float, np.ndarray]:
        """(X0 (3,) m, arc length s_m of X0 from the start, unit tangent (3,) toward increasing s)."""
        self._xq[:] = x
        s = _nearest_polyline_b(self.P, self.S, self.B, self._xq, self._x0, self._t)
        return self._x0.copy(), float(s), self._t.copy()

    def point_at(self, s_m: float) -> np.ndarray:
        """(3,) m: the path point at arc length s_m (clamped to [0, length_m])."""
        s = min(max(float(s_m), 0.0), self.length_m)
        return np.array([np.interp(s, self.S, self.P[:, k]) for k in range(3)])

    def tangent_at(self, s_m: float) -> np.ndarray:
        s = min(max(float(s_m), 0.0), self.length_m)
        i = int(min(max(np.searchsorted(self.S, s, side="right") - 1, 0), len(self.S) - 2))
        d = self.P[i + 1] - self.P[i]
        return d / np.linalg.norm(d)

    def progress_m(self, x_start, x_end) -> float:
        """Signed arc length from X0 of x_start to X0 of x_end (DESIGN section 4 `progress_m`)."""
        return self.nearest(x_end)[1] - self.nearest(x_start)[1]

    # -- timing ----------------------------------------------------------------------------------------
    def s_of_t(self, t_s: float) -> tuple[float, float]:
        """(s m, ds/dt m/s) of the paced target at time t_s."""
        L, v = self.length_m, self.speed_m_s
        t = max(float(t_s), 0.0)
        if self.closed:
            return (v * t) % L, v
        T = L / v                               # one pass
        ph = (t / T) % 2.0
        if ph <= 1.0:
            return 0.5 * L * (1.0 - math.cos(math.pi * ph)), 0.5 * L * math.pi / T * math.sin(math.pi * ph)
        ph -= 1.0
        return 0.5 * L * (1.0 + math.cos(math.pi * ph)), -0.5 * L * math.pi / T * math.sin(math.pi * ph)

    def x_ref(self, t_s: float) -> np.ndarray:
        return self.point_at(self.s_of_t(t_s)[0])

    def q_at(self, s_m: float) -> np.ndarray:
        s = min(max(float(s_m), 0.0), self.length_m)
        return np.array([np.interp(s, self.S, self.Q[:, j]) for j in range(self.dof)])

    def q_ref(self, t_s: float) -> np.ndarray:
        return self.q_at(self.s_of_t(t_s)[0])

    def qdot_ref(self, t_s: float) -> np.ndarray:
        s, sd = self.s_of_t(t_s)
        i = int(min(max(np.searchsorted(self.S, s, side="right") - 1, 0), len(self.S) - 2))
        dqds = (self.Q[i + 1] - self.Q[i]) / max(self.S[i + 1] - self.S[i], 1e-12)
        return dqds * sd

    def q_start(self) -> np.ndarray:
        return self.Q[0].copy()


def _resample(P: np.ndarray, spacing_m: float) -> np.ndarray:
    """Insert points so that no segment is longer than spacing_m (corners are kept)."""
    out = [P[0]]
    for a, b in zip(P[:-1], P[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing_m)))
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
    return np.asarray(out)


def _plane_basis(spec: dict, normal_default, start_default) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = _vec3(spec, "normal", normal_default)
    if np.linalg.norm(n) < 1e-9:
        raise TrajectoryError("trajectory.normal must not be the zero vector")
    n = n / np.linalg.norm(n)
    u = _vec3(spec, "start_dir", start_default)
    u = u - n * (u @ n)
    if np.linalg.norm(u) < 1e-9:
        raise TrajectoryError("trajectory.start_dir must not be parallel to trajectory.normal")
    u = u / np.linalg.norm(u)
    return n, u, np.cross(n, u)


def _circle_through(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """(centre (3,), radius, unit normal (3,)) of the circle through a, b, c (traversed a -> b -> c)."""
    ab, ac = b - a, c - a
    n = np.cross(ab, ac)
    nn = float(n @ n)
    if nn < 1e-12:
        raise TrajectoryError("the default arc points are collinear; give center_m and radius_m")
    center = a + (np.cross(n, ab) * (ac @ ac) + np.cross(ac, n) * (ab @ ab)) / (2.0 * nn)
    return center, float(np.linalg.norm(a - center)), n / math.sqrt(nn)


def _make_cartesian(kind: str, spec: dict, device: Any, kin: Any) -> CartesianPath:
    q_min, q_max, name = _joint_ranges_rad(device, kin, getattr(kin, "dof", None))
    speed = _num(spec, "speed_m_s", DEFAULT_SPEED_M_S, 0.0, 1.0, lo_open=True)
    spacing = 1.0 / _num(spec, "samples_per_m", 500.0, 10.0, 5000.0)
    qa, qb = _default_poses(name, q_min, q_max)
    pa, pb = np.asarray(kin.fk(qa), float), np.asarray(kin.fk(qb), float)
    chord = pb - pa
    closed = False
    labels: list[str]
    if kind in ("line", "waypoints"):
        if kind == "line":
            pts = _points(spec, "points_m", [pa.tolist(), pb.tolist()], 2, 2)
        else:
            # default: start, the hand point of a "via" pose (elbow more flexed than the mid pose: the hand
            # passes closer to the body), end
            qv = _via_pose(name, qa, qb, q_min, q_max)
            pv = np.asarray(kin.fk(qv), float)
            pts = _points(spec, "points_m", [pa.tolist(), pv.tolist(), pb.tolist()], 2)
        P = _resample(pts, spacing)
        corner_idx = {0: 0}
        acc = 0
        for i in range(len(pts) - 1):
            acc += max(1, int(math.ceil(np.linalg.norm(pts[i + 1] - pts[i]) / spacing)))
            corner_idx[i + 1] = acc
        labels = [""] * len(P)
        for i, k in corner_idx.items():
            labels[k] = f"points_m[{i}]"
    elif kind == "arc":
        # default: the circle through the default start, the end, and the hand point of the mid pose with
        # the elbow 15 deg more extended (an arc bulging forward, natural for the arm)
        side = np.cross(chord, [0.0, 0.0, 1.0])
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([0.0, 1.0, 0.0])
        qm = 0.5 * (qa + qb)
        qm[min(2, len(qm) - 1)] -= math.radians(15.0)
        pm = np.asarray(kin.fk(np.clip(qm, q_min, q_max)), float)
        c_def, r_def, n_def = _circle_through(pa, pm, pb)
        center = _vec3(spec, "center_m", c_def)
        radius = _num(spec, "radius_m", r_def, 0.0, 2.0, lo_open=True)
        n, u, w = _plane_basis(spec, n_def, pa - c_def)
        if "start_deg" in spec or "end_deg" in spec or "center_m" in spec or "radius_m" in spec:
            a0 = math.radians(_num(spec, "start_deg", 0.0, -720.0, 720.0))
            a1 = math.radians(_num(spec, "end_deg", 90.0, -720.0, 720.0))
        else:
            a0 = 0.0
            a1 = math.atan2((pb - c_def) @ w, (pb - c_def) @ u)
            if a1 < 0:
                a1 += 2 * math.pi
        if abs(a1 - a0) < 1e-6:
            raise TrajectoryError("trajectory.start_deg and end_deg must differ")
        n_s = max(8, int(math.ceil(radius * abs(a1 - a0) / spacing)))
        ang = np.linspace(a0, a1, n_s + 1)
        P = center + radius * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * w)
        labels = [f"arc at {math.degrees(a):.1f} deg" for a in ang]
    elif kind == "figure8":
        side = np.cross(chord, [0.0, 0.0, 1.0])
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([0.0, 1.0, 0.0])
        if any(k in spec for k in ("center_m", "width_m", "height_m", "normal", "start_dir")):
            center = _vec3(spec, "center_m", np.asarray(kin.fk(0.5 * (qa + qb)), float))
            width = _num(spec, "width_m", 0.6 * np.linalg.norm(chord), 0.0, 2.0, lo_open=True)
            height = _num(spec, "height_m", 0.3 * np.linalg.norm(chord), 0.0, 2.0, lo_open=True)
            n, u, w = _plane_basis(spec, side, chord)
            n_s = max(32, int(math.ceil(2.2 * (width + height) / spacing)))
            ph = np.linspace(0.0, 2.0 * math.pi, n_s + 1)
            P = center + 0.5 * width * np.sin(ph)[:, None] * u + 0.5 * height * np.sin(2 * ph)[:, None] * w
        else:
            # default: the hand path of a joint-space figure eight around the mid pose (60 % of the reach
            # along it, +-12 deg of elbow across it), reachable by construction even for a 3-joint arm
            # whose hand cannot move sideways at shoulder height
            qm = 0.5 * (qa + qb)
            du = 0.3 * (qb - qa)
            dw = np.zeros_like(qm)
            dw[min(2, len(qm) - 1)] = math.radians(12.0)
            n_s = 400
            ph = np.linspace(0.0, 2.0 * math.pi, n_s + 1)
            P = np.array([kin.fk(qm + math.sin(a) * du + math.sin(2 * a) * dw) for a in ph], float)
        labels = [f"figure8 at phase {math.degrees(a):.1f} deg" for a in ph]
        closed = True
    else:  # pragma: no cover - kinds are checked by make_trajectory
        raise TrajectoryError(f"unknown Cartesian kind {kind!r}")

    ik = _IK(kin, q_min, q_max)
    seeds = [qa, qb, 0.5 * (q_min + q_max), q_min + 0.25 * (q_max - q_min), q_min + 0.75 * (q_max - q_min)]
    Q = np.zeros((len(P), len(q_min)))
    q, err = _solve_start(ik, P[0], seeds)
    tol = 1e-3
    for i, x in enumerate(P):
        if i:
            q, err = ik.solve(x, q)
            if err >= tol:         # the continuation may have wandered into a limit: try fresh seeds
                q, err = _solve_start(ik, x, [q] + seeds)
        if err >= tol:
            what = labels[i] or f"sample {i} of {len(P)}"
            raise TrajectoryError(
                f"trajectory point ({x[0]:.3f}, {x[1]:.3f}, {x[2]:.3f}) m ({what}) is not reachable within the "
                f"{name} joint ranges (closest reach {err * 1000:.1f} mm away)")
        Q[i] = q
    return CartesianPath(kind, P, Q, speed, closed)
