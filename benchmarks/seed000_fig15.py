"""Seed 000 Fig. 15: triangle tracking with a push at the forearm, PID vs DIM+AP on pam3.

All three joints track a 0.05 Hz triangle, 16 +/- 15 deg (the seed gives the amplitude; the offset is Table 3's),
for 32 s from rest. At 25 s a push at the hand (the forearm's end): 5 N for 0.1 s (the seed gives no
magnitude; this is a light tap that moves the elbow by a few degrees, as in the seed's figure), pointing down
(-z, against the muscles' lift: the primary case the checks use) and, for robustness, up, backward (-x,
toward the body) and forward (+x).

Per joint and controller, against the same run without the push (so tracking lag and ripple cancel):
swing = max |q_push - q_free| in the 7 s after the push; settle = time from the push until
|q_push - q_free| stays within 0.5 deg. A fifth case pushes down at the triangle's peak (30 s).

Diagnosis of the primary case, printed with it (`diagnosis`): (1) the same 5 N is not the same push for both:
the elbow torque J^T f grows with flexion, and DIM+AP leads the rising reference (arm about 2.5 deg higher at
25 s) where PID lags, so DIM+AP's arm takes a larger torque impulse; (2) the passive part: the free run's
commands replayed open loop with the push show the muscles alone bring the arm back within about 1 s; what
the controller adds (overshoot after release, and the 4-5 s settle) is its integral action. Toward a push,
eq. 36 with the seed's gamma changes the output by gamma e ||u_r||^2 / (||u_r||^2 + eps) ~ gamma e per
period, an integrator of gamma / T = 0.16 V/(deg s) beside PID's kI = 0.2 V/(deg s) (kP = 0.001 V/deg is
negligible), so per unit of torque impulse the two respond alike. Seed: PID about 1.5 s and 3 deg on the elbow, visible swing on the shoulder; DIM+AP about
1.2 s and 1.4 deg, no visible swing on the shoulder. Must hold: DIM+AP settles faster and swings less on the
elbow (down push). Results: benchmarks/results/seed000_fig15.{json,md}, seed000_fig15_push.png.
"""
from __future__ import annotations

import json
import time

import numpy as np

from benchmarks.seed000_common import DT, JOINT_LABELS, RESULTS, mpl, passive_run, peak_rss_mb

NAME = "seed000_fig15"
TRAJECTORY = {"kind": "triangle", "frequency_hz": 0.05, "amplitude_deg": 15.0, "offset_deg": 16.0}
DURATION_S = 37.0
PUSH_T_S = 25.0
PUSH_S = 0.1
PUSH_N = 5.0
WINDOW_S = 7.0                     # the response is judged over this long after the push
DIRECTIONS = {"down": (0.0, 0.0, -1.0), "up": (0.0, 0.0, 1.0), "backward": (-1.0, 0.0, 0.0),
              "forward": (1.0, 0.0, 0.0)}
# (label, push time, direction): the first is the primary case of the checks. The triangle rises from its
# bottom at 20 s to its peak at 30 s; "at the peak" shows how the outcome depends on the phase of the push.
PUSHES = [("down", PUSH_T_S, "down"), ("up", PUSH_T_S, "up"), ("backward", PUSH_T_S, "backward"),
          ("forward", PUSH_T_S, "forward"), ("down, at the peak (30 s)", 30.0, "down")]
BAND_DEG = 0.5
SEED = {"pid": {"settle_s": 1.5, "elbow_swing_deg": 3.0}, "dim_ap": {"settle_s": 1.2, "elbow_swing_deg": 1.4}}


def _response(free, pushed, t_push: float = PUSH_T_S) -> dict:
    d = np.degrees(pushed.samples["q"] - free.samples["q"])
    t = free.samples["t_s"]
    k0 = int(np.searchsorted(t, t_push))
    k1 = int(np.searchsorted(t, t_push + WINDOW_S))
    after = np.abs(d[k0:k1])
    swing = after.max(axis=0)
    settle = []
    for j in range(d.shape[1]):
        out = np.nonzero(after[:, j] > BAND_DEG)[0]
        settle.append(float((out[-1] + 1) * (t[1] - t[0])) if len(out) else 0.0)
    horizon = float(t[min(k1, len(t) - 1)] - t_push)
    return {"swing_deg": swing.tolist(), "settle_s": settle,
            "settled_within_run": [s < horizon - 0.5 for s in settle],
            "t_peak_s": (after.argmax(axis=0) * (t[1] - t[0])).tolist()}


def _impulse_nms(run_pushed, t_push: float, force_n) -> np.ndarray:
    """(dof,) joint torque impulse of the push, N m s: sum of J(q)^T f dt over the push (q of the pushed run)."""
    from sim.devices import Sizing, kinematics

    kin = kinematics("pam3", Sizing())
    t = run_pushed.samples["t_s"]
    ks = np.nonzero((t >= t_push) & (t < t_push + PUSH_S))[0]
    f = np.asarray(force_n, float)
    return sum(kin.jacobian(run_pushed.samples["q"][k]).T @ f for k in ks) * DT


def _open_loop_swing(free, t_push: float, force_n) -> list[float]:
    """Max |q_push - q_free| (deg) over the window when the free run's applied commands are replayed open
    loop, with and without the push: the arm's passive response at the same operating point."""
    from sim.devices import make_plant

    cmds = free.samples["applied"]
    qs = []
    for push in (False, True):
        plant = make_plant("pam3")
        obs = plant.reset(None)
        q = np.empty_like(free.samples["q"])
        f = np.asarray(force_n, float)
        for k in range(cmds.shape[0]):
            if push:
                plant.set_hand_force(f if t_push <= obs.t_s < t_push + PUSH_S else None)
            plant.write(cmds[k])
            q[k] = obs.q
            plant.step()
            obs = plant.read()
        qs.append(q)
    t = free.samples["t_s"]
    k0, k1 = int(np.searchsorted(t, t_push)), int(np.searchsorted(t, t_push + WINDOW_S))
    return np.degrees(np.abs(qs[1][k0:k1] - qs[0][k0:k1])).max(axis=0).tolist()


def run(plots: bool = True, write: bool = True) -> dict:
    t0 = time.perf_counter()
    free = {c: passive_run(c, TRAJECTORY, DURATION_S) for c in ("pid", "dim_ap")}
    res, pushed_runs = {}, {}
    for name, t_push, direction in PUSHES:
        f = [PUSH_N * v for v in DIRECTIONS[direction]]
        for c in ("pid", "dim_ap"):
            r = passive_run(c, TRAJECTORY, DURATION_S,
                            disturbances=[{"t_s": t_push, "duration_s": PUSH_S, "force_n": f}])
            res.setdefault(name, {})[c] = dict(_response(free[c], r, t_push), t_push_s=t_push)
            if name == "down":
                pushed_runs[c] = r
    diagnosis = {}
    f_down = [PUSH_N * v for v in DIRECTIONS["down"]]
    for c in ("pid", "dim_ap"):
        imp = _impulse_nms(pushed_runs[c], PUSH_T_S, f_down)
        diagnosis[c] = {"impulse_nms": imp.tolist(),
                        "lead_deg": np.degrees(free[c].samples["q"][int(round(PUSH_T_S / DT))]
                                               - free[c].samples["q_ref"][int(round(PUSH_T_S / DT))]).tolist(),
                        "open_loop_swing_deg": _open_loop_swing(free[c], PUSH_T_S, f_down),
                        "swing_per_impulse_deg_per_nms": (np.array(res["down"][c]["swing_deg"])
                                                          / np.abs(imp)).tolist()}
    down = res["down"]
    checks = {
        "elbow (down push): DIM+AP settles faster than PID":
            bool(down["dim_ap"]["settle_s"][2] < down["pid"]["settle_s"][2]),
        "elbow (down push): DIM+AP swings less than PID":
            bool(down["dim_ap"]["swing_deg"][2] < down["pid"]["swing_deg"][2]),
    }
    peak = res["down, at the peak (30 s)"]
    secondary = {
        "elbow (down push at the peak): DIM+AP settles faster than PID":
            bool(peak["dim_ap"]["settle_s"][2] < peak["pid"]["settle_s"][2]),
        "elbow (down push at the peak): DIM+AP swings less than PID":
            bool(peak["dim_ap"]["swing_deg"][2] < peak["pid"]["swing_deg"][2]),
    }
    out = {"name": NAME, "trajectory": TRAJECTORY, "duration_s": DURATION_S, "window_s": WINDOW_S,
           "secondary": secondary,
           "push": {"t_s": PUSH_T_S, "duration_s": PUSH_S, "force_n": PUSH_N, "band_deg": BAND_DEG},
           "seed": SEED, "results": res, "diagnosis": diagnosis, "checks": checks, "all_checks_pass": all(checks.values()),
           "peak_rss_mb": peak_rss_mb(), "bench_wall_s": time.perf_counter() - t0}
    text = _table(out)
    print(text)
    if write:
        RESULTS.mkdir(parents=True, exist_ok=True)
        if plots:
            out["plots"] = _plots(free, pushed_runs)
        (RESULTS / f"{NAME}.json").write_text(json.dumps(out, indent=2))
        (RESULTS / f"{NAME}.md").write_text(text + "\n" + "".join(f"\n![{p}]({p})\n" for p in out.get("plots", [])))
    return out


def _table(out: dict) -> str:
    p = out["push"]
    lines = [f"## Seed 000 Fig. 15 reproduced: triangle 16 +/- 15 deg, 0.05 Hz; {p['force_n']:g} N push at the "
             f"hand for {p['duration_s']:g} s at {p['t_s']:g} s", "",
             "Swing = max |q_push - q_no_push| (deg); settle = time until it stays within "
             f"{p['band_deg']} deg (s). Seed: PID ~1.5 s / ~3 deg elbow, DIM+AP ~1.2 s / ~1.4 deg.", "",
             "| push | controller | swing abd / flex / elbow (deg) | settle abd / flex / elbow (s) |",
             "|---|---|---|---|"]
    for name, rows in out["results"].items():
        for c, r in rows.items():
            lines.append(f"| {name} | {'DIM+AP' if c == 'dim_ap' else 'PID'} | "
                         + " / ".join(f"{v:.2f}" for v in r["swing_deg"]) + " | "
                         + " / ".join(f"{v:.2f}" for v in r["settle_s"]) + " |")
    lines += ["", "Down push at 25 s, why (see the module docstring): arm position against the reference at "
              "the push (deg, + = ahead), the push's joint torque impulse J^T f dt (N m s), the swing of the "
              "free run's commands replayed open loop with the push (deg: the muscles alone), closed-loop "
              "swing per unit impulse (deg per N m s)", "",
              "| controller | lead at push (deg) | impulse (N m s) | open-loop swing (deg) | swing / impulse |",
              "|---|---|---|---|---|"]
    for c, d in out["diagnosis"].items():
        lines.append(f"| {'DIM+AP' if c == 'dim_ap' else 'PID'} | "
                     + " | ".join(" / ".join(f"{v:{fm}}" for v in d[k]) for k, fm in
                                  (("lead_deg", "+.2f"), ("impulse_nms", ".4f"), ("open_loop_swing_deg", ".2f"),
                                   ("swing_per_impulse_deg_per_nms", ".1f"))) + " |")
    lines += ["", "| check | holds |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else 'NO'} |" for k, v in out["checks"].items()]
    lines += [f"| (secondary) {k} | {'yes' if v else 'no'} |" for k, v in out["secondary"].items()]
    return "\n".join(lines)


def _plots(free: dict, pushed: dict) -> list[str]:
    plt = mpl()
    fig, axes = plt.subplots(3, 1, figsize=(11, 8.5), sharex=True)
    for row, j in enumerate((2, 1, 0)):           # the seed's panels: elbow, shoulder flexion, abduction
        ax = axes[row]
        s = pushed["pid"].samples
        m = s["t_s"] >= 15.0
        ax.plot(s["t_s"][m], np.degrees(s["q_ref"][m, j]), "k--", lw=1.1, label="reference")
        for c, col, lab in (("pid", "tab:blue", "PID"), ("dim_ap", "tab:red", "DIM+AP")):
            s = pushed[c].samples
            ax.plot(s["t_s"][m], np.degrees(s["q"][m, j]), color=col, lw=1.0, label=lab)
        ax.axvspan(PUSH_T_S, PUSH_T_S + PUSH_S, color="0.8")
        ax.set_ylabel(f"{JOINT_LABELS[j].split(' ', 1)[1]} (deg)")
        ax.legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"pam3: triangle tracking, {PUSH_N:g} N push down at the hand at {PUSH_T_S:g} s (seed 000 Fig. 15)")
    axes[-1].set_xlim(15.0, 32.0)
    fig.tight_layout()
    f = RESULTS / "seed000_fig15_push.png"
    fig.savefig(f, dpi=80)
    plt.close(fig)
    return [f.name]


if __name__ == "__main__":
    run()
