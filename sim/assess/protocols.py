"""The three assessment protocols (see `sim.assess` for what they measure and the sources).

Each protocol is written once, as a generator of steps (`rom_steps`, `workspace_steps`, `reaching_steps`): it
yields `Start` (the centre posture) and then `Run` requests (a phase: its time limit, its stop rule and the
instruction the patient is given), receives each phase's samples (`rig.Phase`) back, and returns its results
and trials. One driver runs them: the session core (`sim.session.core.SessionCore`), through
`sim.assess.live.LiveAssessment`, one control period at a time; a live assessment session paces that core to the
clock, `sim.assess.run_assessment` (`exo assess`) steps it as fast as it goes. So a live assessment and an
offline one of the same settings run the same code on the same samples, and give the same results.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from outcomes.metrics import (
    SMOOTH_CUTOFF_HZ,
    SMOOTH_RATE_HZ,
    count_speed_peaks,
    lowpass,
    path_length_ratio,
    sparc,
)
from sim.assess.rig import AssessmentError, Phase, RigLike, angle_between_deg, fk_grid
from sim.session.placement import APPROACH_S, SETTLE_S

__all__ = [
    "Run",
    "Start",
    "centre_pose",
    "centre_pose_for",
    "longest_s",
    "reaching_steps",
    "rom_steps",
    "summarise",
    "workspace_steps",
]

# Starting posture of every protocol, deg: the hand in front of the body, the upper arm near vertical so that
# holding the arm there takes little shoulder strength (F_g = 0), and every reaching target 10 cm away in the
# horizontal plane inside the joint ranges (searched over a grid of postures for the least strength needed
# at the worst target). pam3's small ranges leave few such postures, all with the arm abducted.
_CENTRE_DEG = {"motor5": (10.0, 0.0, 75.0, 0.0, 0.0), "motor3": (10.0, 0.0, 75.0), "pam3": (25.0, 20.0, 80.0)}
_CENTRE_FRACTIONS = (0.5, 0.25, 0.75)

DIRECTIONS_8 = [(math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0) for a in range(0, 360, 45)]
SPEED_FLOOR_M_S = 0.01  # below this a hand is at rest whatever its peak speed (sensor noise, tremor)
ONSET_FRACTION = 0.10  # movement onset / offset: 10 % of the trial's peak speed


@dataclass
class Start:
    """Step: the arm at the centre posture q0 (rad), handed to the transparent chain; answered with None."""

    q0: np.ndarray
    instruction: dict = field(default_factory=lambda: {"step": "start"})


@dataclass
class Run:
    """Step: one phase of up to max_s s; `stop(phase_so_far, n)` asked every `check_every` samples; the
    instruction the patient is given meanwhile (`step`: move | reach | return | hold | go, and what: the
    joint and the limit it goes toward, the direction, the target). Answered with the phase's samples."""

    max_s: float
    stop: Callable[[Phase, int], bool] | None = None
    instruction: dict = field(default_factory=dict)
    check_every: int = 20


#: What a protocol's steps are: yields Start / Run, is sent None / the phase (a `Phase` after each Run),
#: returns the protocol's output.
Steps = Generator["Start | Run", Any, Any]


def centre_pose(rig: RigLike) -> np.ndarray:
    """The centre posture of the rig's device (rad): `centre_pose_for(rig.desc)`."""
    return centre_pose_for(rig.desc)


def centre_pose_for(d: Any) -> np.ndarray:
    """Every protocol's starting posture (rad) for a device description (`PlantDescription`)."""
    if d.device in _CENTRE_DEG and len(_CENTRE_DEG[d.device]) == d.dof:
        return np.radians(_CENTRE_DEG[d.device])
    f = np.resize(np.asarray(_CENTRE_FRACTIONS), d.dof)
    return d.q_min + f * (d.q_max - d.q_min)


def longest_s(protocol: str, options: dict, dof: int) -> float:
    """The longest a protocol can run (s of plant time) with these options (`sim.assess.check_options`) on an
    arm of `dof` joints: every phase to its time limit, and a PAM arm's approach first. A driver's bound for a
    protocol that never ends."""
    steps: dict[str, Callable[..., Steps]] = {
        "rom": rom_steps,
        "workspace": workspace_steps,
        "reaching": reaching_steps,
    }
    o = {
        k: p.default
        for k, p in inspect.signature(steps[protocol]).parameters.items()
        if p.kind is p.KEYWORD_ONLY
    }
    o.update(options)
    if protocol == "rom":  # per joint: toward each limit, then back
        s = dof * (2 * o["max_s"] + o["return_s"])
    elif protocol == "workspace":  # 8 directions and up, each there and back
        s = (len(DIRECTIONS_8) + 1) * (o["max_s"] + o["return_s"])
    else:  # per trial: the hold, the reach, the return
        s = len(DIRECTIONS_8) * o["repetitions"] * (max(o["hold_s"]) + o["reach_max_s"] + o["return_s"])
    return float(s) + APPROACH_S + SETTLE_S


def _stats(values: list) -> dict:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return {"median": None, "iqr": [None, None], "mean": None, "sd": None, "n": 0}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {
        "median": float(med),
        "iqr": [float(q1), float(q3)],
        "mean": float(v.mean()),
        "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
        "n": int(v.size),
    }


def summarise(trials: list[dict], keys: tuple[str, ...]) -> dict:
    """{key: {median, iqr [q1, q3], mean, sd, n}} over the trials' non-null values."""
    return {k: _stats([t.get(k) for t in trials]) for k in keys}


def _speed(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Low-passed position and hand speed (outcomes.metrics' smoothing: SMOOTH_CUTOFF_HZ zero-phase)."""
    fs = 1.0 / dt
    xf = lowpass(x, fs, SMOOTH_CUTOFF_HZ)
    v = lowpass(np.gradient(xf, dt, axis=0), fs, SMOOTH_CUTOFF_HZ)
    return xf, v


def _settle_rule(rig: RigLike, target: np.ndarray, radius: float, hold_s: float):
    """Stop when the hand has been within `radius` of `target` for hold_s."""
    need = max(1, int(round(hold_s / rig.dt)))

    def stop(ph: Phase, n: int) -> bool:
        if n < need:
            return False
        return bool(np.all(np.linalg.norm(ph.x[n - need : n] - target, axis=1) < radius))

    return stop


def _return_to(rig: RigLike, x_centre: np.ndarray, max_s: float, pace_s: float, which: dict) -> Steps:
    rig.goal.move(rig.obs.x_ee, x_centre, rig.t + 0.2, pace_s)
    return (yield Run(max_s, _settle_rule(rig, x_centre, 0.01, 0.2), {"step": "return", **which}))


# ---------------------------------------------------------------------------------------------------------- rom
def rom_steps(
    rig: RigLike,
    *,
    max_s: float = 8.0,
    plateau_s: float = 1.0,
    plateau_deg: float = 0.5,
    return_s: float = 4.0,
) -> Steps:
    """Active range of motion: for each joint in turn, from the centre posture, as far as the patient can
    toward the joint's upper limit, then toward its lower limit, the other joints aiming at the centre
    posture. A direction ends when the joint has moved less than plateau_deg in plateau_s, or after max_s."""
    d = rig.desc
    q_c = centre_pose(rig)
    yield Start(q_c)
    trials = []
    n_joints = len(d.joint_names)
    beyond = math.radians(15.0)  # the patient aims past the limit: "as far as you can"
    for j, name in enumerate(d.joint_names):
        reached = {}
        for side, lim in (("max", d.q_max[j] + beyond), ("min", d.q_min[j] - beyond)):
            goal = q_c.copy()
            goal[j] = lim
            rig.goal.q[:] = goal
            ph = yield Run(
                max_s,
                _plateau_joint(rig, j, plateau_s, math.radians(plateau_deg)),
                {
                    "step": "move",
                    "joint": name,
                    "joint_index": j,
                    "toward": side,
                    "limit_deg": math.degrees(d.q_max[j] if side == "max" else d.q_min[j]),
                    "trial": j,
                    "trials": n_joints,
                },
            )
            if len(ph.t):
                qj = ph.q[:, j]
                reached[side] = float(qj.max() if side == "max" else qj.min())
            else:
                reached[side] = float(rig.obs.q[j])
            if not rig.ok:
                break
        rig.goal.q[:] = q_c
        if rig.ok:
            yield Run(
                return_s,
                _plateau_joint(rig, j, 0.5, math.radians(plateau_deg)),
                {"step": "return", "joint": name, "joint_index": j, "trial": j, "trials": n_joints},
            )
        lo = min(reached.get("min", q_c[j]), q_c[j])
        hi = max(reached.get("max", q_c[j]), q_c[j])
        # a joint on its hard stop can read a hair beyond it (contact softness): the device range bounds
        # what the assessment can measure
        lo_c, hi_c = max(lo, d.q_min[j]), min(hi, d.q_max[j])
        trials.append(
            {
                "joint": name,
                "min_deg": math.degrees(lo_c),
                "max_deg": math.degrees(hi_c),
                "rom_deg": math.degrees(hi_c - lo_c),
                "start_deg": math.degrees(q_c[j]),
                "device_min_deg": math.degrees(d.q_min[j]),
                "device_max_deg": math.degrees(d.q_max[j]),
                "at_device_limit": [
                    bool(lo_c - d.q_min[j] < math.radians(6.0)),
                    bool(d.q_max[j] - hi_c < math.radians(6.0)),
                ],
            }
        )
        if not rig.ok:
            break
    results = {
        "rom_deg": {t["joint"]: t["rom_deg"] for t in trials},
        "min_deg": {t["joint"]: t["min_deg"] for t in trials},
        "max_deg": {t["joint"]: t["max_deg"] for t in trials},
        "share_of_device_range": {
            t["joint"]: t["rom_deg"] / (t["device_max_deg"] - t["device_min_deg"]) for t in trials
        },
    }
    return results, trials


def _plateau_joint(rig: RigLike, j: int, plateau_s: float, tol_rad: float):
    need = max(1, int(round(plateau_s / rig.dt)))

    def stop(ph: Phase, n: int) -> bool:
        if n < need + int(0.5 / rig.dt):
            return False
        w = ph.q[n - need : n, j]
        return bool(w.max() - w.min() < tol_rad)

    return stop


# ---------------------------------------------------------------------------------------------------- workspace
def workspace_steps(
    rig: RigLike,
    *,
    max_s: float = 8.0,
    plateau_s: float = 1.0,
    plateau_m: float = 0.005,
    return_s: float = 5.0,
    pace_m_s: float = 0.15,
) -> Steps:
    """Reach as far as possible from the centre in the 8 horizontal directions (every 45 deg, 0 = +x,
    forward) and straight up. A direction ends when the hand has gained less than plateau_m along it in
    plateau_s, or after max_s; the hand then returns to the centre. Returns (results, trials, figure data)."""
    from scipy.spatial import ConvexHull, QhullError

    q_c = centre_pose(rig)
    yield Start(q_c)
    c = np.asarray(rig.obs.x_ee, float).copy()
    dirs = [(f"{a} deg", np.array(u)) for a, u in zip(range(0, 360, 45), DIRECTIONS_8, strict=True)]
    dirs.append(("up", np.array([0.0, 0.0, 1.0])))
    trials, horiz, allpts = [], [c[None, :]], [c[None, :]]
    far = 0.6
    for i, (name, u) in enumerate(dirs):
        x_start = np.asarray(rig.obs.x_ee, float).copy()
        rig.goal.move(x_start, c + far * u, rig.t + 0.2, far / pace_m_s)
        step = {"step": "reach", "direction": name, "unit": u.tolist(), "trial": i, "trials": len(dirs)}
        ph = yield Run(max_s, _plateau_along(rig, c, u, plateau_s, plateau_m), step)
        pts = ph.x[::10] if len(ph.x) else rig.obs.x_ee[None, :]
        along = (pts - c) @ u
        k = int(np.argmax(along))
        q_far = ph.q[::10][k] if len(ph.q) else rig.obs.q
        # a real patient (no virtual one) has no strength model: what limited the reach is then range or effort
        util = rig.patient.utilisation(q_far) if rig.patient is not None else np.zeros(1)
        d = rig.desc
        near_lim = (q_far - d.q_min < math.radians(6.0)) | (d.q_max - q_far < math.radians(6.0))
        limit = (
            "strength"
            if util.max() > 0.95
            else "joint_range"
            if near_lim.any()
            else "time"
            if ph.stopped_by == "time"
            else "effort"
        )
        trials.append(
            {
                "direction": name,
                "unit": u.tolist(),
                "reach_m": float(along[k]),
                "farthest_m": pts[k].tolist(),
                "duration_s": float(len(ph.t) * rig.dt),
                "limited_by": limit,
                "strength_used": float(util.max()) if rig.patient is not None else None,
            }
        )
        allpts.append(pts)
        if name != "up":
            horiz.append(pts)
        if not rig.ok:
            break
        yield from _return_to(rig, c, return_s, 1.0, {"trial": i, "trials": len(dirs)})
    H = np.vstack(horiz)
    A = np.vstack(allpts)
    area = volume = None
    try:
        area = float(ConvexHull(H[:, :2]).volume)  # a 2-D hull's "volume" is its area
    except (QhullError, ValueError):
        pass
    try:
        volume = float(ConvexHull(A).volume)
    except (QhullError, ValueError):
        pass
    # the device's workspace: its joint ranges through the forward kinematics
    W = fk_grid(rig.kin, rig.desc.q_min, rig.desc.q_max)
    # in the height band the horizontal reaches covered (a PAM arm's hand rises and sinks more than a motor
    # arm's), at least +-2 cm: the patient's area and the device's are then projections of the same slab
    half = max(0.02, float(np.max(np.abs(H[:, 2] - c[2])))) if len(H) else 0.02
    band = W[np.abs(W[:, 2] - c[2]) <= half]
    dev_area = dev_volume = None
    try:
        dev_volume = float(ConvexHull(W).volume)
        dev_area = float(ConvexHull(band[:, :2]).volume) if len(band) >= 3 else None
    except (QhullError, ValueError):
        pass
    results = {
        "area_m2": area,
        "volume_m3": volume,
        "reach_m": {t["direction"]: t["reach_m"] for t in trials},
        "centre_m": c.tolist(),
        "device_area_m2": dev_area,
        "device_volume_m3": dev_volume,
        "volume_share": (volume / dev_volume) if volume and dev_volume else None,
    }
    return results, trials, {"centre": c, "horizontal": H, "all": A, "device": W}


def _plateau_along(rig: RigLike, c: np.ndarray, u: np.ndarray, plateau_s: float, tol_m: float):
    need = max(1, int(round(plateau_s / rig.dt)))

    def stop(ph: Phase, n: int) -> bool:
        if n < need + int(0.8 / rig.dt):
            return False
        a = (ph.x[:n] - c) @ u
        return bool(a[n - need : n].max() - a[: n - need].max() < tol_m)

    return stop


# ----------------------------------------------------------------------------------------------------- reaching
REACH_KEYS = (
    "reaction_time_s",
    "movement_time_s",
    "path_length_ratio",
    "peak_speed_m_s",
    "initial_direction_error_deg",
    "sparc",
    "speed_maxima_count",
)


def reaching_steps(
    rig: RigLike,
    rng: np.random.Generator,
    *,
    repetitions: int = 3,
    distance_m: float = 0.10,
    target_radius_m: float = 0.01,
    hold_s: tuple[float, float] = (1.25, 1.75),
    reach_max_s: float = 3.0,
    return_s: float = 4.0,
    pace_m_s: float = 0.30,
    reaction_s: float | None = None,
) -> Steps:
    """Centre-out reaching to 8 targets (every 45 deg, `distance_m` from the centre in the horizontal plane),
    each `repetitions` times in a seeded random order (all targets once per block). A trial: hold at the
    centre for a random hold_s; the target appears; the patient reacts after their reaction delay and reaches
    at their pace (a minimum-jerk plan of peak speed pace_m_s that a weak patient cannot keep up with); the
    trial ends when the hand has stayed 0.3 s in the target, or reach_max_s after the target appeared; the
    hand returns to the centre."""
    q_c = centre_pose(rig)
    yield Start(q_c)
    c = np.asarray(rig.obs.x_ee, float).copy()
    targets = [c + distance_m * np.array(u) for u in DIRECTIONS_8]
    _check_reachable(rig, [c] + targets)
    order = [int(i) for _ in range(repetitions) for i in rng.permutation(8)]
    # the virtual patient's reaction delay: 0.25 s, 1 s more per unit of strength fraction below 0.25, plus
    # up to 0.1 s of jitter (our model; the VirtualPatient itself reacts at once)
    frac = rig.patient.fraction if rig.patient is not None else 0.25
    rt_mean = 0.25 + max(0.0, 0.25 - frac) * 1.0 if reaction_s is None else float(reaction_s)
    fs = 1.0 / rig.dt
    step = max(1, int(round(fs / SMOOTH_RATE_HZ)))
    trials = []
    for k, ti in enumerate(order):
        tgt = targets[ti]
        hold = float(rng.uniform(*hold_s))
        rig.goal.hold(c)
        which = {"trial": k, "trials": len(order)}
        pre = yield Run(hold, None, {"step": "hold", "centre_m": c.tolist(), **which})
        t_on = rig.t
        delay = rt_mean + float(rng.uniform(0.0, 0.1))
        x0 = np.asarray(rig.obs.x_ee, float).copy()
        L = float(np.linalg.norm(tgt - x0))
        rig.goal.move(x0, tgt, t_on + delay, 1.875 * max(L, 1e-3) / pace_m_s)
        ph = yield Run(
            reach_max_s,
            _settle_rule(rig, tgt, target_radius_m, 0.3),
            {
                "step": "go",
                "target": ti,
                "direction_deg": 45.0 * ti,
                "target_m": tgt.tolist(),
                "radius_m": target_radius_m,
                **which,
            },
        )
        keep = int(round(0.2 / rig.dt))
        T = np.r_[pre.t[-keep:], ph.t]
        X = np.vstack([pre.x[-keep:], ph.x])
        trial = {
            "trial": k,
            "target": ti,
            "direction_deg": 45.0 * ti,
            "target_m": tgt.tolist(),
            "hold_s": hold,
            "reached": ph.stopped_by == "rule",
        }
        trial.update(_reach_metrics(T, X, t_on, c, tgt, rig.dt, step, target_radius_m))
        trials.append(trial)
        if not rig.ok:
            break
        yield from _return_to(rig, c, return_s, 1.0, which)
        if not rig.ok:
            break
    results = summarise(trials, REACH_KEYS)
    results["targets_reached"] = int(sum(t["reached"] for t in trials))
    results["trials"] = len(trials)
    results["centre_m"] = c.tolist()
    results["distance_m"] = distance_m
    results["per_target"] = []
    for i in range(8):
        ts = [t for t in trials if t["target"] == i]
        row = {
            "target": i,
            "direction_deg": 45.0 * i,
            "target_m": targets[i].tolist(),
            "reached": int(sum(t["reached"] for t in ts)),
            "n": len(ts),
        }
        row.update({key: _stats([t.get(key) for t in ts])["median"] for key in REACH_KEYS})
        results["per_target"].append(row)
    return results, trials


def _check_reachable(rig: RigLike, points: list[np.ndarray]) -> None:
    from sim.trajectories import make_trajectory

    for p in points[1:]:
        try:
            make_trajectory(
                {"kind": "line", "points_m": [points[0].tolist(), p.tolist()], "samples_per_m": 50.0},
                rig.desc,
                rig.kin,
            )
        except ValueError as exc:
            raise AssessmentError(
                f"distance_m: a reaching target is outside the {rig.desc.device} workspace: {exc}"
            ) from None


def _first_valley(speed: np.ndarray, delta: float) -> int | None:
    """Index of the first speed minimum after the first maximum (hysteresis delta, as count_speed_peaks)."""
    hi, seeking_max, lo, lo_i = -np.inf, True, np.inf, 0
    for i, v in enumerate(speed):
        if seeking_max:
            hi = max(hi, v)
            if hi - v >= delta and hi >= delta:
                seeking_max, lo, lo_i = False, v, i
        else:
            if v < lo:
                lo, lo_i = v, i
            if v - lo >= delta:
                return lo_i
    return None if seeking_max else lo_i


def _reach_metrics(
    T: np.ndarray,
    X: np.ndarray,
    t_on: float,
    start: np.ndarray,
    tgt: np.ndarray,
    dt: float,
    step: int,
    radius: float,
) -> dict:
    out: dict[str, Any] = {k: None for k in REACH_KEYS}
    if len(T) < 10:
        return out
    xf, v = _speed(X, dt)
    sp = np.linalg.norm(v, axis=1)
    w = T >= t_on
    if not np.any(w):
        return out
    Tw, Xw, Sw = T[w], xf[w], sp[w]
    peak = float(Sw.max())
    if peak < SPEED_FLOOR_M_S:
        return out
    thr = max(ONSET_FRACTION * peak, SPEED_FLOOR_M_S)
    # onset: the speed toward the target first above the threshold, and above what the hand's tremor and
    # sway gave while it held the centre (1.5 x the largest approach speed in the hold before the target)
    u = (tgt - start) / max(float(np.linalg.norm(tgt - start)), 1e-9)
    approach_all = np.gradient(xf @ u, dt)
    approach = approach_all[w]
    if np.any(~w):
        thr_on = max(thr, 1.5 * float(np.max(np.abs(approach_all[~w]))))
    else:
        thr_on = thr
    above = np.nonzero(approach > thr_on)[0]
    if above.size == 0:
        return out
    i0 = int(above[0])
    ipk = i0 + int(np.argmax(Sw[i0:]))
    dist = np.linalg.norm(Xw - tgt, axis=1)
    inside = np.nonzero((dist < radius) & (Sw < thr) & (np.arange(len(Sw)) > ipk))[0]
    if inside.size:
        i1 = int(inside[0])
    else:
        entered = np.nonzero((dist < radius) & (np.arange(len(Sw)) > ipk))[0]
        i1 = int(entered[0]) if entered.size else len(Sw) - 1
    i1 = max(i1, i0 + 2)
    out["reaction_time_s"] = float(Tw[i0] - t_on)
    out["movement_time_s"] = float(Tw[min(i1, len(Tw) - 1)] - Tw[i0])
    out["peak_speed_m_s"] = float(Sw[i0 : i1 + 1].max())
    out["path_length_ratio"] = path_length_ratio(Xw[i0 : i1 + 1], float(np.linalg.norm(tgt - start)))
    seg = Sw[i0 : i1 + 1]
    iv = _first_valley(seg, ONSET_FRACTION * float(seg.max()))
    i_init = i0 + (iv if iv is not None else len(seg) - 1)
    out["initial_direction_error_deg"] = angle_between_deg(tgt - Xw[i0], Xw[i_init] - Xw[i0])
    rs = seg[::step]
    if rs.size >= 3 and float(rs.max()) > 0:
        out["sparc"] = sparc(rs, 1.0 / (dt * step))
        out["speed_maxima_count"] = count_speed_peaks(rs, ONSET_FRACTION)
    out["end_error_m"] = float(dist[min(i1, len(dist) - 1)])
    return out
