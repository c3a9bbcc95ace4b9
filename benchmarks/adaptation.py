"""Assist-as-needed on the MuJoCo virtual patients: success in the touch-the-ball game with and without adaptation.

Each profile plays the game on motor5 in active mode (MFASMC, K1 = 800 N/m, the default forward-and-up line,
`game.ball_timeout_s` = 4 s, radius 3 cm) twice: with fixed settings (support 0 %) and with `[adaptation]`
adapting support (`controllers.adaptation`: band 70-85 %, a window of WINDOW balls, support 0-100 %, at most
MAX_RATE %/min), wired through the session core as a live session runs it (`sim.scenario.run_scenario`). The
table gives per profile and run: balls, success over the run and over the last window, balls to band (the
ball at which the windowed success first lies in the band), final support % and K1.

Why the game needs a setting to be a real test (measured while wiring it, motor5, 30 s, 4 s time limit): as
the profiles stand, success does not depend on support or K1. weak_tremor touched 9 of 13 balls at every K1
from 100 to 1600 N/m (K1 = 0 ends in the deviation stop: K1 keeps the hand on the path, it does not move it
along); with support 10-100 % it touched 5 of 12 (fewer), because F_g in the admittance (seed 001 eq. 29) is
an upward velocity bias: the hand is carried to the path's top and held there. The reason: the simulated
interaction sensors are tared for the limb's weight and the limb's mass rides in the MJCF, carried by the
robot's velocity loop, so a weak virtual patient is never weak against gravity and support has nothing to
carry. A time limit, radius or path speed alone does not change that. The setting here: the patient leaves a
share `unheld` of their arm's weight on the cuff (they cannot hold it up), a constant downward hand force
`unheld * W` over the run (`[[disturbance]] force_n`; W = 16.3 N, `sim.devices.arm_support_force_n`, the
default 75 kg patient), which support_pct = 100 `unheld` cancels. The tiring patient is `moderate` with
fatigue over a minute (`fatigue_s` = 60 s, `fatigue_floor` = 0.3): its intent fades while the weight stays.
K1 is held (it does not change success here); support is what adapts.

Measured (`exo bench --only adaptation`, 150 s per run, on a loaded 2-core machine, 526 s wall):

    profile      run       balls  success  last window  balls to band  final support %
    moderate     fixed       42     12 %      17 %          never           0.0
    moderate     adaptive    92     74 %     100 %            18            4.5
    weak_tremor  fixed       42     12 %      17 %          never           0.0
    weak_tremor  adaptive    42     14 %       0 %          never          20.0  (its maximum)
    tiring       fixed       42     12 %      17 %          never           0.0
    tiring       adaptive    49     37 %      17 %            22           15.1

Without support the hand sinks to the path's low end and 88 % of the balls are missed; with adaptation the
moderate patient's windowed success enters the band at ball 18 with 4.5 % support, and the tiring one is given
more (15.1 %). The weak patient never enters the band: success is not monotone in support here. F_g beyond
the unheld weight lifts the hand to the path's top end, and a 0.4 N patient cannot bring it back down; the
staircase, which assumes more assistance never lowers success, answers those misses with more support, up to
the therapist's maximum. The support that works for this patient is a narrow window, about the unheld 8 %
plus or minus intent / W = 0.4 / 16.3 = 2.5 % (an estimate), narrower than the staircase's first steps: held
fixed at 8 % the same weak patient touches 21 of 28 balls in 60 s (75 %, inside the band). With smaller steps
(`step` 0.02, 200 s) it enters the band at ball 26, then leaves it: a run of misses raises support past the
window again (13.3 % at the end, 35 % success over 65 balls, 17 % over the last window). Open:
a law that also withdraws when misses happen at the top end (the direction of the failure), or support that
acts as a weight compensation and not as an admittance bias.

Results: benchmarks/results/adaptation.{json,md}.
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor

from benchmarks.seed000_common import peak_rss_mb, write_results

NAME = "adaptation"
DURATION_S = 150.0
TIMEOUT_S = 4.0
WINDOW = 6
MAX_RATE = 60.0
STEP = 0.05
ARM_WEIGHT_N = 16.3
BAND = (0.70, 0.85)
SUPPORT_MAX = 20.0
PROFILES = {  # name: (profile, overrides, unheld share of the arm's weight)
    "moderate": ("moderate", {}, 0.08),
    "weak_tremor": ("weak_tremor", {}, 0.08),
    "tiring": ("moderate", {"fatigue_s": 60.0, "fatigue_floor": 0.3}, 0.08),
}


def scenario(profile: str, adapt: bool) -> dict:
    base, overrides, unheld = PROFILES[profile]
    scn = {
        "device": "motor5",
        "mode": "active",
        "controller": "mfasmc",
        "duration_s": DURATION_S,
        "seed": 2,
        "trajectory": {"kind": "line"},
        "params": {"K1": 800.0, "support_pct": 0.0},
        "patient": {"profile": base, **overrides},
        "game": {"ball_timeout_s": TIMEOUT_S},
        "disturbance": [
            {"t_s": 0.0, "duration_s": DURATION_S, "force_n": [0.0, 0.0, -unheld * ARM_WEIGHT_N]}
        ],
    }
    if adapt:
        scn["adaptation"] = {
            "adapt": ["support"],
            "target_success": list(BAND),
            "window_balls": WINDOW,
            "support_pct_min": 0.0,
            "support_pct_max": SUPPORT_MAX,
            "max_rate_per_min": MAX_RATE,
            "step": STEP,
        }
    return scn


def _balls_to_band(outcomes: list[int]) -> int | None:
    for k in range(WINDOW, len(outcomes) + 1):
        r = sum(outcomes[k - WINDOW : k]) / WINDOW
        if BAND[0] - 1e-12 <= r <= BAND[1] + 1e-12:
            return k
    return None


def one(args: tuple[str, bool]) -> dict:
    from sim.scenario import run_scenario

    profile, adapt = args
    r = run_scenario(scenario(profile, adapt), keep_samples=False)
    outcomes = [
        1 if e["kind"] == "game.touch" else 0 for e in r.events if e["kind"] in ("game.touch", "game.miss")
    ]
    last = outcomes[-WINDOW:]
    params = [e for e in r.events if e["kind"] in ("params.changed",)]
    support = params[-1]["data"]["changes"]["support_pct"]["new"] if params else 0.0
    return {
        "profile": profile,
        "adaptation": adapt,
        "balls": len(outcomes),
        "success_rate": sum(outcomes) / len(outcomes) if outcomes else None,
        "last_window_success_rate": sum(last) / len(last) if last else None,
        "balls_to_band": _balls_to_band(outcomes),
        "final_support_pct": support,
        "final_K1": 800.0,
        "support_changes": len(params),
        "adaptation_steps": sum(e["kind"] == "adaptation" for e in r.events),
        "metrics_adaptation": r.metrics.get("adaptation"),
        "safety_events": r.metrics["safety_events"],
        "wall_s": r.wall_s,
    }


def run(write: bool = True) -> dict:
    t0 = time.perf_counter()
    jobs = [(p, a) for p in PROFILES for a in (False, True)]
    with ProcessPoolExecutor(max_workers=2) as pool:
        rows = list(pool.map(one, jobs))
    res = {f"{r['profile']}/{'adaptive' if r['adaptation'] else 'fixed'}": r for r in rows}
    inside = lambda r: r is not None and BAND[0] - 1e-9 <= r <= BAND[1] + 1e-9  # noqa: E731
    weak = res["weak_tremor/adaptive"]
    goals = {  # not reached yet (see the module docstring: success is not monotone in support)
        "weak_tremor with adaptation enters the band": weak["balls_to_band"] is not None,
        "weak_tremor with adaptation ends in the band (last window)": inside(
            weak["last_window_success_rate"]
        ),
    }
    checks = {
        "moderate with adaptation enters the band": res["moderate/adaptive"]["balls_to_band"] is not None,
        "adaptation raises moderate's success over the run": res["moderate/adaptive"]["success_rate"]
        > res["moderate/fixed"]["success_rate"],
        "a stronger patient (moderate) ends with less support than weak_tremor": res["moderate/adaptive"][
            "final_support_pct"
        ]
        < weak["final_support_pct"],
        "the tiring patient gets support back (ends with more support than the same patient untired)": res[
            "tiring/adaptive"
        ]["final_support_pct"]
        > res["moderate/adaptive"]["final_support_pct"],
        "without adaptation weak_tremor's success is outside the band": not inside(
            res["weak_tremor/fixed"]["success_rate"]
        ),
    }
    out = {
        "name": NAME,
        "duration_s": DURATION_S,
        "ball_timeout_s": TIMEOUT_S,
        "window_balls": WINDOW,
        "band": list(BAND),
        "results": res,
        "checks": checks,
        "goals": goals,
        "all_checks_pass": all(checks.values()),
        "weak_balls_to_band": weak["balls_to_band"],
        "peak_rss_mb": peak_rss_mb(),
        "bench_wall_s": time.perf_counter() - t0,
    }
    text = _table(out)
    print(text)
    if write:
        write_results(NAME, out, text)
    return out


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def _table(out: dict) -> str:
    lines = [
        f"## Assist-as-needed on motor5 (active, {out['duration_s']:g} s, ball time limit "
        f"{out['ball_timeout_s']:g} s, band {_pct(out['band'][0])}-{_pct(out['band'][1])}, window "
        f"{out['window_balls']} balls)",
        "",
        "| profile | unheld arm weight | run | balls | success (run) | success (last window) | balls to band "
        "| final support % | final K1 (N/m) | support changes |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in out["results"].values():
        unheld = PROFILES[r["profile"]][2]
        lines.append(
            f"| {r['profile']} | {100 * unheld:.0f} % | {'adaptive' if r['adaptation'] else 'fixed'} | "
            f"{r['balls']} | {_pct(r['success_rate'])} | {_pct(r['last_window_success_rate'])} | "
            f"{r['balls_to_band'] if r['balls_to_band'] is not None else 'never'} | "
            f"{r['final_support_pct']:.1f} | {r['final_K1']:.0f} | {r['support_changes']} |"
        )
    b = out["weak_balls_to_band"]
    lines.append("")
    lines.append(
        f"weak_tremor with adaptation: windowed success enters the band at ball {b}."
        if b is not None
        else "weak_tremor with adaptation: windowed success never entered the band."
    )
    lines += ["", "| check | holds |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else '**no**'} |" for k, v in out["checks"].items()]
    lines += [f"| goal: {k} | {'yes' if v else '**not yet**'} |" for k, v in out["goals"].items()]
    lines.append(f"\npeak RSS {out['peak_rss_mb']:.0f} MB, whole benchmark {out['bench_wall_s']:.1f} s wall")
    return "\n".join(lines)


if __name__ == "__main__":
    run()
