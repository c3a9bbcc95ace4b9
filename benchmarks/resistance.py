"""Resistance mode vs active mode: for the same progress along the path, how much more the patient works.

Resistance (DESIGN section 1, seed 001 "provide some resistance for resisted exercise") is the active chain
with the compensation force turned against the hand's motion along the path, magnitude `resistance_n`.
The same seeded `moderate` virtual patient pushes along the reference for 6 s in both modes. In resistance
mode we search (bisection) the patient strength that gives the same progress as active mode at strength 1,
then compare the patient's effort: mean |tau_h| (N m, the true interaction torque, noise-free) and the
mechanical work the patient does on the robot, W = sum(tau_h . qdot) dt (J). Also printed: what the same
patient achieves in resistance mode without trying harder.

Devices: motor5 and motor3 (seed 001 arm, the Fig. 11/12 reach), and pam3 - where the active chain itself
goes beyond both seeds (valve-driven PAMs that only pull): its path deviation and velocity tracking are
printed too. Each run is a session of the session core (`benchmarks.seed001_fig11_12.simulate`), the arm placed
at the path's start (a PAM arm brought there with its muscles filled, `sim.session.placement`). Results:
benchmarks/results/resistance.{json,md}.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.seed000_common import peak_rss_mb, write_results
from benchmarks.seed001_fig11_12 import DT, simulate

NAME = "resistance"
DURATION_S = 6.0
PATIENT = {"pause_rate_hz": 0.0, "jump_rate_hz": 0.0}  # steady effort: a clean comparison
CASES = {  # device: (resistance_n, patient force_n, sizing or None for the seed arm)
    "motor5": (1.0, 0.6, None),
    "motor3": (1.0, 0.6, None),
    "pam3": (1.0, 1.0, {}),
}


def _run(device, mode, strength, res_n, force_n, sizing):
    params = {} if mode == "active" else {"resistance_n": res_n}
    r = simulate(
        device,
        params,
        mode=mode,
        profile="moderate",
        duration_s=DURATION_S,
        seed=11,
        trajectory=None if sizing is None else {"kind": "line"},  # pam3: its default reach
        sizing=sizing,
        patient_kw={**PATIENT, "force_n": force_n, "strength": strength},
    )
    tau, qd = r["tau_true"], r["qdot"]
    return {
        "strength": strength,
        "progress_m": float(r["s"][-1] - r["s"][0]),
        "mean_abs_tau_h_nm": float(np.abs(tau).mean()),
        "patient_work_j": float(np.sum(tau * qd) * DT),
        "max_deviation_mm": float(r["dev"].max() * 1000),
        "mean_deviation_mm": float(r["dev"].mean() * 1000),
        "vel_rmse_rad_s": np.sqrt(np.mean((r["qdot"] - r["qdot_d"]) ** 2, axis=0)).round(4).tolist(),
        "mean_resistance_n": float(-np.mean(r["fg_t"])) if mode == "resistance" else 0.0,
        "realtime_factor": float(DURATION_S / r["wall_s"]),
    }


def run(write: bool = True) -> dict:
    t0 = time.perf_counter()
    results = {}
    checks = {}
    for device, (res_n, force_n, sizing) in CASES.items():
        act = _run(device, "active", 1.0, res_n, force_n, sizing)
        same = _run(device, "resistance", 1.0, res_n, force_n, sizing)
        lo, hi = 1.0, 5.0
        best = None
        for _ in range(8):  # bisection on strength for the same progress
            mid = 0.5 * (lo + hi)
            r = _run(device, "resistance", mid, res_n, force_n, sizing)
            if best is None or abs(r["progress_m"] - act["progress_m"]) < abs(
                best["progress_m"] - act["progress_m"]
            ):
                best = r
            if r["progress_m"] < act["progress_m"]:
                lo = mid
            else:
                hi = mid
        results[device] = {
            "resistance_n": res_n,
            "active": act,
            "resistance_same_strength": same,
            "resistance_same_progress": best,
        }
        matched = abs(best["progress_m"] - act["progress_m"]) <= 0.05 * abs(act["progress_m"]) + 0.005
        checks[f"{device}: same progress matched (within 5 %)"] = bool(matched)
        checks[f"{device}: more patient effort in resistance (mean abs tau_h and work)"] = bool(
            best["mean_abs_tau_h_nm"] > 1.1 * act["mean_abs_tau_h_nm"]
            and best["patient_work_j"] > 1.1 * act["patient_work_j"]
        )
        checks[f"{device}: same patient progresses less against resistance"] = bool(
            same["progress_m"] < act["progress_m"]
        )
    out = {
        "name": NAME,
        "duration_s": DURATION_S,
        "results": results,
        "checks": checks,
        "all_checks_pass": all(checks.values()),
        "peak_rss_mb": peak_rss_mb(),
        "bench_wall_s": time.perf_counter() - t0,
    }
    text = _table(out)
    print(text)
    if write:
        write_results(NAME, out, text)
    return out


def _table(out: dict) -> str:
    lines = [
        "## Resistance vs active mode (moderate patient pushing along the path, 6 s)",
        "",
        "| device | run | strength | progress (m) | mean abs tau_h (N m) | patient work (J) | mean resistance (N) "
        "| max / mean deviation (mm) | vel. RMSE (rad/s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for device, r in out["results"].items():
        for name, key in (
            ("active", "active"),
            (f"resistance {r['resistance_n']:g} N, same patient", "resistance_same_strength"),
            (f"resistance {r['resistance_n']:g} N, same progress", "resistance_same_progress"),
        ):
            m = r[key]
            lines.append(
                f"| {device} | {name} | {m['strength']:.2f} | {m['progress_m']:.3f} | "
                f"{m['mean_abs_tau_h_nm']:.3f} | {m['patient_work_j']:.3f} | {m['mean_resistance_n']:.2f} | "
                f"{m['max_deviation_mm']:.1f} / {m['mean_deviation_mm']:.1f} | "
                f"{', '.join(f'{v:.3f}' for v in m['vel_rmse_rad_s'])} |"
            )
        a, b = r["active"], r["resistance_same_progress"]
        lines.append(
            f"| {device} | effort ratio resistance/active at the same progress | | | "
            f"{b['mean_abs_tau_h_nm'] / max(a['mean_abs_tau_h_nm'], 1e-12):.2f}x | "
            f"{b['patient_work_j'] / max(a['patient_work_j'], 1e-12):.2f}x | | | |"
        )
    lines += ["", "| check | holds |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else '**no**'} |" for k, v in out["checks"].items()]
    lines.append(f"\npeak RSS {out['peak_rss_mb']:.0f} MB, whole benchmark {out['bench_wall_s']:.1f} s wall")
    return "\n".join(lines)


if __name__ == "__main__":
    run()
