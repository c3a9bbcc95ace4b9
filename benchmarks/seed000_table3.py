"""Seed 000 Table 3 and Fig. 12/14: pam3 passive, PID vs DIM+AP on the 0.05 Hz decaying sine.

All three joints track 16 + 15 e^(-t/40 s) sin(2 pi 0.05 t - pi/2) deg at once for 60 s (three periods;
the seed gives neither the decay constant nor the length, Fig. 14 shows about three periods), starting from
rest on the lower stops. PID: kP = 0.001, kI = 0.2, kD = 0 V/deg; DIM+AP: n = 6, gamma = 0.00016,
eps = 1e-4, thresholds by eq. 35, weights from zero. RMSE (eq. 37) over the whole run.

Printed and kept (benchmarks/results/seed000_table3.{json,md}, seed000_fig12_loops.png,
seed000_fig14_tracking.png): RMSE per joint beside the seed's, the ratio DIM+AP/PID, and the open-loop
hysteresis width of the simulated plant under eq. 30 (% of the output range) at 0.05/0.1/0.2 Hz.
Must hold: DIM+AP below PID on every joint, ratio <= 0.8 on each. Goal: at or below the seed's DIM+AP.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.seed000_common import (
    JOINT_LABELS,
    RESULTS,
    fmt,
    mpl,
    open_loop_widths,
    passive_run,
    peak_rss_mb,
    rmse_deg,
    write_results,
)

NAME = "seed000_table3"
SEED_PID = (1.4834, 1.1826, 1.4951)
SEED_DIMAP = (1.1076, 0.7504, 0.8678)
DURATION_S = 60.0
TRAJECTORY = {
    "kind": "decaying_sine",
    "frequency_hz": 0.05,
    "amplitude_deg": 15.0,
    "offset_deg": 16.0,
    "decay_s": 40.0,
}


def run(plots: bool = True, write: bool = True) -> dict:
    t0 = time.perf_counter()
    runs = {c: passive_run(c, TRAJECTORY, DURATION_S) for c in ("pid", "dim_ap")}
    rm = {c: rmse_deg(r) for c, r in runs.items()}
    ratio = rm["dim_ap"] / rm["pid"]
    widths = open_loop_widths()
    checks = {}
    for j, label in enumerate(JOINT_LABELS):
        checks[f"{label}: DIM+AP below PID"] = bool(rm["dim_ap"][j] < rm["pid"][j])
        checks[f"{label}: DIM+AP/PID <= 0.8"] = bool(ratio[j] <= 0.8)
    goals = {
        f"{label}: DIM+AP at or below the seed's {SEED_DIMAP[j]}": bool(rm["dim_ap"][j] <= SEED_DIMAP[j])
        for j, label in enumerate(JOINT_LABELS)
    }
    out = {
        "name": NAME,
        "duration_s": DURATION_S,
        "trajectory": TRAJECTORY,
        "rmse_deg": {
            "pid": rm["pid"].tolist(),
            "dim_ap": rm["dim_ap"].tolist(),
            "seed_pid": list(SEED_PID),
            "seed_dim_ap": list(SEED_DIMAP),
        },
        "ratio_dim_ap_over_pid": ratio.tolist(),
        "seed_ratio": (np.array(SEED_DIMAP) / np.array(SEED_PID)).tolist(),
        "open_loop_hysteresis": {
            k: {f: {kk: vv for kk, vv in v.items() if kk not in ("u", "y")} for f, v in rows.items()}
            for k, rows in widths.items()
        },
        "realtime_factor": {c: r.metrics["realtime_factor"] for c, r in runs.items()},
        "safety_events": {c: len(r.metrics["safety_events"]) for c, r in runs.items()},
        "checks": checks,
        "goals": goals,
        "all_checks_pass": all(checks.values()),
        "peak_rss_mb": peak_rss_mb(),
        "bench_wall_s": time.perf_counter() - t0,
    }
    text = _table(out)
    print(text)
    if write:
        RESULTS.mkdir(parents=True, exist_ok=True)
        if plots:
            out["plots"] = _plots(runs, widths)
        write_results(NAME, out, text)
    return out


def _table(out: dict) -> str:
    r = out["rmse_deg"]
    lines = [
        "## Seed 000 Table 3 reproduced: RMSE (deg), pam3 passive, 0.05 Hz decaying sine 16 +/- 15 deg",
        "",
        "| | PAM1 | PAM2 | PAM3 |",
        "|---|---|---|---|",
        "| PID (ours) | " + " | ".join(fmt(v) for v in r["pid"]) + " |",
        "| PID (seed) | " + " | ".join(fmt(v) for v in r["seed_pid"]) + " |",
        "| DIM+AP (ours) | " + " | ".join(fmt(v) for v in r["dim_ap"]) + " |",
        "| DIM+AP (seed) | " + " | ".join(fmt(v) for v in r["seed_dim_ap"]) + " |",
        "| DIM+AP/PID (ours) | " + " | ".join(fmt(v, 3) for v in out["ratio_dim_ap_over_pid"]) + " |",
        "| DIM+AP/PID (seed) | " + " | ".join(fmt(v, 3) for v in out["seed_ratio"]) + " |",
        "",
        "Open-loop hysteresis of the simulated plant (seed eq. 30, one joint driven): loop width in % of "
        "the output range (asymmetry %)",
        "",
        "| joint | 0.05 Hz | 0.1 Hz | 0.2 Hz |",
        "|---|---|---|---|",
    ]
    for label, rows in out["open_loop_hysteresis"].items():
        lines.append(
            f"| {label} | "
            + " | ".join(f"{v['width_pct']:.1f} ({v['asymmetry_pct']:.1f})" for v in rows.values())
            + " |"
        )
    lines += ["", "| check | holds |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else 'NO'} |" for k, v in out["checks"].items()]
    lines += [f"| goal: {k} | {'yes' if v else 'no'} |" for k, v in out["goals"].items()]
    lines += [
        "",
        f"Realtime factor: PID {out['realtime_factor']['pid']:.1f}x, DIM+AP "
        f"{out['realtime_factor']['dim_ap']:.1f}x (whole closed loop incl. safety and logging); "
        f"peak RSS {out['peak_rss_mb']:.0f} MB.",
    ]
    return "\n".join(lines)


def _plots(runs: dict, widths: dict) -> list[str]:
    plt = mpl()
    files = []
    # Fig. 14: tracking of the three joints (the seed's panels a/b/c are elbow, shoulder flexion, abduction)
    fig, axes = plt.subplots(3, 2, figsize=(13, 9), sharex=True)
    t = runs["pid"].samples["t_s"]
    for row, j in enumerate((2, 1, 0)):
        ax, ae = axes[row, 0], axes[row, 1]
        ax.plot(t, np.degrees(runs["pid"].samples["q_d"][:, j]), "k--", lw=1.2, label="reference")
        for c, col, lab in (("pid", "tab:blue", "PID"), ("dim_ap", "tab:red", "DIM+AP")):
            s = runs[c].samples
            ax.plot(s["t_s"], np.degrees(s["q"][:, j]), color=col, lw=0.9, label=lab)
            ae.plot(s["t_s"], np.degrees(s["q"][:, j] - s["q_d"][:, j]), color=col, lw=0.8, label=lab)
        ax.set_ylabel(f"{JOINT_LABELS[j].split(' ', 1)[1]} (deg)")
        ae.set_ylabel("error (deg)")
        ax.legend(loc="upper right", fontsize=8)
        ae.axhline(0, color="k", lw=0.5)
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    fig.suptitle("pam3 passive: 0.05 Hz decaying sine (seed 000 Fig. 14)")
    fig.tight_layout()
    f = RESULTS / "seed000_fig14_tracking.png"
    fig.savefig(f, dpi=80)
    plt.close(fig)
    files.append(f.name)
    # Fig. 12: open-loop loops, every joint, three frequencies
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    for ax, (label, rows) in zip(axes, widths.items(), strict=True):
        for f_hz, v in rows.items():
            ax.plot(v["u"], v["y"], lw=1.2, label=f"{f_hz} Hz: width {v['width_pct']:.0f} %")
        ax.set_title(label)
        ax.set_xlabel("valve input u (V)")
        ax.set_ylabel("joint angle (deg)")
        ax.legend(fontsize=8)
    fig.suptitle("Open-loop hysteresis, u = 2.5 sin(2 pi f t - pi/2) + 2.6 V (seed 000 eq. 30, Fig. 12)")
    fig.tight_layout()
    f = RESULTS / "seed000_fig12_loops.png"
    fig.savefig(f, dpi=80)
    plt.close(fig)
    files.append(f.name)
    return files


if __name__ == "__main__":
    run()
