"""Seed 001 Fig. 11/12 on motor5 and motor3: the compensation force F_gy and the stiffness K1 in active mode.

Seed 001 section 3.2/3.3: 6 s of active training, T = 1 ms, the patient's interaction torque (Fig. 10) stops
at t = 4.5 s; MFA filter sigma = 0.05, admittance K2 = 2, MFASMC mu = 2, eta = 1, lambda = 2, rho = 0.3,
q = 900, eps = 10, Gamma = diag(85, 25, 3, 1, 2) (diag(85, 25, 3) for motor3).
- Fig. 11 (K1 = 800): F_gy = -2 N travels shorter, +2 N longer than 0 N, and after 4.5 s keeps drifting
  down / up along the path.
- Fig. 12 (F_gy = 0): K1 = 800 deviates least from the path, 200 more, 0 is unconstrained; with K1 > 0 the end
  point returns to the path and stops after 4.5 s, with K1 = 0 it stops where it is.

Our set-up: the seed's arm (table 1 lengths: upper arm 277 mm, forearm 220 + 79 mm), a 75 kg patient's arm in
it, joint friction of seed eq. 2, force-sensor noise; the `seed_fig10` virtual patient (irregular intent
along the path with tremor, pauses and jumps, stopping at 4.5 s) instead of the seed's recorded torques; the
reference is a forward reach rising 8 deg, 0.35 m long (the seed does not give its path). Each run is a
session of the session core (`sim.session.SessionCore`, as `exo simulate` and a live session run it, safety
supervisor included), stepped as fast as it goes: the arm placed at the path's start (`start.pose = "path"`),
held there by its drives' gravity torque, which the mode takes over from (`sim.session.placement`).

Checks printed and kept: the orderings, the return-and-stop after 4.5 s (within 5 mm of the path and slower
than 1 mm/s within 1 s), the K1 = 0 stop (loosely: under a tenth of its speed while pushed; and to the K1 > 0
standard: under 1 mm/s within 1 s), and the MFASMC velocity-tracking RMSE per joint.
Results: benchmarks/results/seed001_fig11_12.{json,md} and seed001_fig10/11/12/13 PNGs.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from benchmarks.seed000_common import RESULTS, peak_rss_mb, write_results

NAME = "seed001_fig11_12"

DURATION_S = 6.0
STOP_S = 4.5
DT = 0.001
SEED_SIZING = {"upper_arm_length_mm": 277.0, "forearm_length_mm": 299.0, "body_mass_kg": 75.0}
PATH_START_POSE_DEG = (15.0, -20.0, 110.0, 0.0, 0.0)
PATH_RISE_DEG = 8.0
PATH_LENGTH_M = 0.35
WINDOW_S = 0.2  # speed = net displacement over this window (averages sensor noise)


def bench_points(kin) -> list:
    """The reference of the reproduction: a 0.35 m forward reach rising 8 deg from a low, near pose (its two
    points, m)."""
    pa = kin.fk(np.radians(PATH_START_POSE_DEG[: kin.dof]))
    th = math.radians(PATH_RISE_DEG)
    pb = pa + PATH_LENGTH_M * np.array([math.cos(th), 0.0, math.sin(th)])
    return [pa.tolist(), pb.tolist()]


def spec_of(
    device: str,
    params: dict,
    *,
    mode: str = "active",
    profile: str = "seed_fig10",
    patient_kw: dict | None = None,
    duration_s: float = DURATION_S,
    seed: int = 7,
    trajectory: dict | None = None,
    sizing: dict | None = None,
) -> dict:
    """The session spec of one run (`sim.session.SessionCore`, the spec a live session's `backend.runtime.spec`
    builds): the arm placed at the path's start (`start.pose = "path"`), no game, no heartbeat watchdog (no
    client to watch), the supervisor's other limits as a live session's. path_points_m: the line's two points
    (default `bench_points`)."""
    from sim.devices import Sizing, kinematics

    sizing = dict(SEED_SIZING if sizing is None else sizing)
    if trajectory is None:
        points = bench_points(kinematics(device, Sizing(**sizing)))
        trajectory = {"kind": "line", "points_m": points, "speed_m_s": 0.05}
    pkw = {"stop_after_s": STOP_S} if profile == "seed_fig10" else {}
    pkw.update(patient_kw or {})
    return {
        "device": device,
        "mode": mode,
        "controller": "mfasmc",
        "trajectory": trajectory,
        "params": params,
        "sizing": sizing,
        "virtual_patient": {"profile": profile, **pkw},
        "safety": {"heartbeat_timeout_s": None},
        "game": {"enabled": False},
        "start": {"pose": "path"},
        "duration_s": duration_s,
        "seed": seed,
        "settle_s": 0.0,
    }


def simulate(device: str, params: dict, **spec_kw) -> dict:
    """One closed-loop run of the session core (`sim.session.SessionCore`, as `exo simulate` and a live session
    run it), stepped as fast as it goes; returns its samples' time series (arrays, from the core's own rows:
    `outcomes.columns`), what the rows do not hold (F_g along the path, the patient's true torque), and the
    loop's wall time."""
    from outcomes.columns import signals
    from sim.session import SessionCore

    spec = spec_of(device, params, **spec_kw)
    core = SessionCore(spec)
    plant = core.plant
    n = int(round(spec["duration_s"] / DT))
    dof = core.dof
    FGT = np.zeros(n)
    TRUE_TAU = np.zeros((n, dof))
    try:
        t0 = time.perf_counter()
        core.start()
        k = 0
        while not core.done and k < n:
            core.step()
            tel = core.last_telemetry
            FGT[k] = tel["F_g"] @ tel["tangent"]
            TRUE_TAU[k] = plant.true_tau_h()
            k += 1
        wall = time.perf_counter() - t0
        core.flush()
        rows = np.concatenate([r for _, r in core.take_chunks()])
        events = core.take_events()
        resets = int(core.last_telemetry["mfasmc_resets"][0])
        path = core.trajectory
    finally:
        core.close()
    stops = [e for e in events if e["kind"].startswith("safety.")]
    if len(rows) != n or core.end_reason != "completed":
        raise RuntimeError(
            f"{device} {spec['mode']} {params}: the run ended early ({core.end_reason}): {stops}"
        )
    sig = signals(core.columns, rows)
    t = sig["t_s"] - sig["t_s"][0]
    return {
        "t": t,
        "x": sig["x_ee"],
        "s": sig["s_m"],
        "dev": sig["deviation_m"],
        "qdot": sig["qdot"],
        "qdot_d": sig["qdot_d"],
        "tau_h": sig["tau_h"],
        "tau_f": sig["tau_h_f"],
        "tau_true": TRUE_TAU,
        "u": sig["u_applied"],
        "fg_t": FGT,
        "wall_s": wall,
        "path": path,
        "resets": resets,
        "dof": dof,
        "safety_events": stops,
    }


def _speed(x: np.ndarray, k: int, w: int) -> float:
    """Mean hand speed (m/s) over the window ending at sample k."""
    return float(np.linalg.norm(x[k] - x[max(k - w, 0)]) / (w * DT))


def metrics(r: dict) -> dict:
    t, s, dev, x = r["t"], r["s"], r["dev"], r["x"]
    w = int(WINDOW_S / DT)
    k45 = int(STOP_S / DT)
    k55 = int((STOP_S + 1.0) / DT)
    speed = np.array([_speed(x, k, w) for k in range(len(t))])
    # settle: first time after 4.5 s from which the end point stays within 5 mm of the path and below 1 mm/s
    ok = (dev < 5e-3) & (speed < 1e-3)
    settle = None
    for k in range(k45, len(t)):
        if ok[k:].all():
            settle = float(t[k] - STOP_S)
            break
    # still: first time after 4.5 s from which the end point stays below 1 mm/s (wherever it is)
    still = None
    slow = speed < 1e-3
    for k in range(k45, len(t)):
        if slow[k:].all():
            still = float(t[k] - STOP_S)
            break
    vel_err = r["qdot"] - r["qdot_d"]
    return {
        "progress_m": float(s[-1] - s[0]),
        "progress_at_stop_m": float(s[k45] - s[0]),
        "drift_after_stop_m": float(s[-1] - s[k45]),
        "max_deviation_mm": float(dev.max() * 1000),
        "deviation_at_stop_mm": float(dev[k45] * 1000),
        "deviation_1s_after_stop_mm": float(dev[k55] * 1000),
        "speed_1s_after_stop_mm_s": float(speed[k55] * 1000),
        "speed_end_mm_s": float(speed[-1] * 1000),
        "displacement_last_1s_mm": float(np.linalg.norm(x[-1] - x[-int(1.0 / DT)]) * 1000),
        "settle_after_stop_s": settle,
        "still_after_stop_s": still,
        "vel_rmse_rad_s": np.sqrt(np.mean(vel_err**2, axis=0)).round(5).tolist(),
        "mfasmc_resets": r["resets"],
        "mean_abs_tau_h_nm": float(np.abs(r["tau_true"][:k45]).mean()),
        "mean_active_speed_mm_s": float(
            np.linalg.norm(np.diff(x[:k45], axis=0), axis=1).sum() / STOP_S * 1000
        ),
        "realtime_factor": float(DURATION_S / r["wall_s"]),
    }


def _plots(runs: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    colors = {
        "-2": "tab:blue",
        "0": "tab:green",
        "2": "tab:red",
        "800": "tab:green",
        "200": "tab:orange",
        "0k": "tab:purple",
    }
    for fig_name, sweep, label in (("fig11", "F_gy", "F_gy = {} N"), ("fig12", "K1", "K1 = {}")):
        fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
        for row, device in enumerate(("motor5", "motor3")):
            keys = [k for k in runs if k[0] == device and k[1] == sweep]
            ax3, axs, axd = axes[row]
            path = runs[keys[0]]["run"]["path"]
            ax3.plot(path.P[:, 0], path.P[:, 2], "k--", lw=2, label="reference path")
            for key in keys:
                r = runs[key]["run"]
                v = key[2]
                c = colors["0k" if (sweep == "K1" and v == 0) else str(int(v))]
                k45 = int(STOP_S / DT)
                ax3.plot(r["x"][:, 0], r["x"][:, 2], color=c, label=label.format(v))
                ax3.plot(r["x"][k45, 0], r["x"][k45, 2], "o", color=c, ms=5)
                axs.plot(r["t"], r["s"] - r["s"][0], color=c, label=label.format(v))
                axd.plot(r["t"], r["dev"] * 1000, color=c, label=label.format(v))
            ax3.set_title(f"{device}: end-point path, side view (dot: t = 4.5 s)")
            ax3.set_xlabel("x forward (m)")
            ax3.set_ylabel("z up (m)")
            ax3.axis("equal")
            ax3.legend(fontsize=8)
            for ax in (axs, axd):
                ax.axvline(STOP_S, color="grey", ls=":", lw=1)
                ax.set_xlabel("t (s)")
                ax.legend(fontsize=8)
            axs.set_ylabel("progress along the path s - s0 (m)")
            axd.set_ylabel("distance to the path |X - X0| (mm)")
            axs.set_title(f"{device}: progress (tau_h stops at 4.5 s)")
            axd.set_title(f"{device}: deviation from the path")
        title = (
            "Seed 001 Fig. 11 reproduced: compensation force F_gy (K1 = 800, K2 = 2)"
            if sweep == "F_gy"
            else "Seed 001 Fig. 12 reproduced: stiffness K1 (F_gy = 0, K2 = 2)"
        )
        fig.suptitle(title)
        fig.tight_layout()
        f = out / f"seed001_{fig_name}.png"
        fig.savefig(f, dpi=90)
        plt.close(fig)
        files.append(f.name)
    # Fig. 10-like: the patient's torques; Fig. 13-like: velocity tracking (motor5, K1 = 800, F_gy = 0)
    r = runs[("motor5", "K1", 800.0)]["run"]
    fig, axes = plt.subplots(5, 1, figsize=(11, 10), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(r["t"], r["tau_h"][:, j], lw=0.6, color="0.6", label="measured tau_h (eq. 30, noisy)")
        ax.plot(r["t"], r["tau_f"][:, j], lw=1.2, color="tab:blue", label="MFA filtered (eq. 33, sigma 0.05)")
        ax.set_ylabel(f"joint {j + 1} (N m)")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(
        "Seed 001 Fig. 10 / 6(a) analogue: seed_fig10 patient's interaction torque, raw and filtered"
    )
    fig.tight_layout()
    f = out / "seed001_fig10_tau_h.png"
    fig.savefig(f, dpi=90)
    plt.close(fig)
    files.append(f.name)
    fig, axes = plt.subplots(6, 1, figsize=(11, 12), sharex=True)
    axes[0].plot(r["t"], r["u"])
    axes[0].set_ylabel("u (N m)")
    axes[0].set_title("control input (eq. 16)")
    for j in range(5):
        ax = axes[j + 1]
        ax.plot(r["t"], r["qdot_d"][:, j], color="tab:red", lw=1.2, label="target qdot_d (eq. 29)")
        ax.plot(r["t"], r["qdot"][:, j], color="tab:blue", lw=0.8, label="joint speed")
        ax.set_ylabel(f"joint {j + 1} (rad/s)")
    axes[1].legend(fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Seed 001 Fig. 13 analogue: MFASMC velocity tracking, motor5, K1 = 800, F_gy = 0")
    fig.tight_layout()
    f = out / "seed001_fig13_velocity.png"
    fig.savefig(f, dpi=90)
    plt.close(fig)
    files.append(f.name)
    return files


def run(plots: bool = True, write: bool = True) -> dict:
    t_start = time.perf_counter()
    runs = {}
    for device in ("motor5", "motor3"):
        for fgy in (-2.0, 0.0, 2.0):
            r = simulate(device, {"K1": 800.0, "K2": 2.0, "F_g": [0.0, 0.0, fgy]})
            runs[(device, "F_gy", fgy)] = {"run": r, "metrics": metrics(r)}
        for k1 in (800.0, 200.0, 0.0):
            if k1 == 800.0:
                runs[(device, "K1", k1)] = runs[(device, "F_gy", 0.0)]
                continue
            r = simulate(device, {"K1": k1, "K2": 2.0, "F_g": [0.0, 0.0, 0.0]})
            runs[(device, "K1", k1)] = {"run": r, "metrics": metrics(r)}
    checks = {}
    table = {}
    for device in ("motor5", "motor3"):
        m = {k[1:]: v["metrics"] for k, v in runs.items() if k[0] == device}
        p = [m[("F_gy", f)]["progress_m"] for f in (-2.0, 0.0, 2.0)]
        d = [m[("K1", k)]["max_deviation_mm"] for k in (800.0, 200.0, 0.0)]
        checks[f"{device}: progress F_gy -2 < 0 < +2"] = bool(p[0] < p[1] < p[2])
        checks[f"{device}: after 4.5 s F_gy -2 drifts down, +2 up"] = bool(
            m[("F_gy", -2.0)]["drift_after_stop_m"] < 0 < m[("F_gy", 2.0)]["drift_after_stop_m"]
        )
        checks[f"{device}: max deviation K1 800 < 200 < 0"] = bool(d[0] < d[1] < d[2])
        for k1 in (800.0, 200.0):
            mm = m[("K1", k1)]
            checks[f"{device}: K1 {k1:g} back within 5 mm and < 1 mm/s within 1 s of 4.5 s"] = bool(
                mm["settle_after_stop_s"] is not None and mm["settle_after_stop_s"] <= 1.0
            )
        m0 = m[("K1", 0.0)]
        # "stops where it is": below 10 % of its speed while the patient pushed, < 5 mm in the last second
        checks[f"{device}: K1 0 stops where it is (< 10 % of its active speed, < 5 mm in the last 1 s)"] = (
            bool(
                m0["speed_end_mm_s"] < 0.1 * m0["mean_active_speed_mm_s"]
                and m0["displacement_last_1s_mm"] < 5.0
            )
        )
        # the same standard as K1 > 0: slower than 1 mm/s within 1 s of the patient letting go
        checks[f"{device}: K1 0 slower than 1 mm/s within 1 s of 4.5 s (as K1 > 0)"] = bool(
            m0["still_after_stop_s"] is not None and m0["still_after_stop_s"] <= 1.0
        )
        table[device] = {f"{k[0]}={k[1]:g}": v for k, v in m.items()}
    out = {
        "name": NAME,
        "duration_s": DURATION_S,
        "stop_s": STOP_S,
        "sizing": SEED_SIZING,
        "path": {"start_pose_deg": PATH_START_POSE_DEG, "rise_deg": PATH_RISE_DEG, "length_m": PATH_LENGTH_M},
        "params": {
            "sigma": 0.05,
            "K2": 2.0,
            "mu": 2,
            "eta": 1,
            "lambda": 2,
            "rho": 0.3,
            "q": 900,
            "epsilon": 10,
            "Gamma": {"motor5": [85, 25, 3, 1, 2], "motor3": [85, 25, 3]},
        },
        "results": table,
        "checks": checks,
        "all_checks_pass": all(checks.values()),
        "peak_rss_mb": peak_rss_mb(),
        "bench_wall_s": time.perf_counter() - t_start,
    }
    text = _table(out)
    print(text)
    if write:
        RESULTS.mkdir(parents=True, exist_ok=True)
        if plots:
            out["plots"] = _plots(runs, RESULTS)
        write_results(NAME, out, text)
    return out


def _table(out: dict) -> str:
    lines = [
        "## Seed 001 Fig. 11/12 reproduced (active mode, seed_fig10 patient, tau_h stops at 4.5 s)",
        "",
        "| device | run | progress (m) | at 4.5 s (m) | drift after 4.5 s (m) | max dev (mm) | dev 1 s after (mm) "
        "| speed 1 s after (mm/s) | settle (s) | still (s) | speed at 6 s (mm/s) | MFASMC vel. RMSE per joint (rad/s) "
        "| resets |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for device, rows in out["results"].items():
        for run_name, m in rows.items():
            if run_name == "K1=800":
                continue  # the same run as F_gy=0
            name = "K1=800, F_gy=0" if run_name == "F_gy=0" else run_name
            st = "-" if m["settle_after_stop_s"] is None else f"{m['settle_after_stop_s']:.2f}"
            sl = "-" if m["still_after_stop_s"] is None else f"{m['still_after_stop_s']:.2f}"
            lines.append(
                f"| {device} | {name} | {m['progress_m']:.3f} | {m['progress_at_stop_m']:.3f} | "
                f"{m['drift_after_stop_m']:+.3f} | {m['max_deviation_mm']:.1f} | "
                f"{m['deviation_1s_after_stop_mm']:.2f} | {m['speed_1s_after_stop_mm_s']:.2f} | {st} | {sl} | "
                f"{m['speed_end_mm_s']:.2f} | "
                f"{', '.join(f'{v:.3f}' for v in m['vel_rmse_rad_s'])} | {m['mfasmc_resets']} |"
            )
    lines += [
        "",
        "Seed 001: F_gy = -2 N travels shorter and +2 N longer than 0 N, drifting down/up after 4.5 s; "
        "K1 = 800 deviates least, 200 more, 0 most; with K1 > 0 the end point returns to the path and stops, "
        "with K1 = 0 it stops where it is. (The seed gives figures, not numbers.) settle: back within 5 mm of the "
        "path and below 1 mm/s for good; still: below 1 mm/s for good, wherever it is (both counted from 4.5 s).",
        "",
        "| check | holds |",
        "|---|---|",
    ]
    lines += [f"| {k} | {'yes' if v else '**no**'} |" for k, v in out["checks"].items()]
    lines.append(f"\npeak RSS {out['peak_rss_mb']:.0f} MB, whole benchmark {out['bench_wall_s']:.1f} s wall")
    return "\n".join(lines)


if __name__ == "__main__":
    run()
