"""Assist-as-needed on the MuJoCo virtual patients: success in the touch-the-ball game with and without adaptation.

Each profile plays the game on motor5 in active mode (MFASMC, K1 = 800 N/m, the default forward-and-up line,
`game.ball_timeout_s` = 4 s, radius 3 cm) three times: support held at 0 %, support held at 10 % (where the
adaptive run starts), and with `[adaptation]` adapting support (`controllers.adaptation`: band 70-85 %, a
window of WINDOW balls, support 0-SUPPORT_MAX %, step STEP, at most MAX_RATE % of the range per minute),
wired through the session core as a live session runs it (`sim.scenario.run_scenario`). The table gives per
profile and run: balls, success over the run and over the last third of its balls, balls to band (the ball
at which the windowed success first lies in the band), lowest and final support %, final K1.

Why the game needs a setting to be a real test (measured while wiring it, motor5, 30 s, 4 s time limit): as
the profiles stand, success does not depend on support or K1: the simulated interaction sensors are tared for
the limb's weight and the limb's mass rides in the MJCF, carried by the robot's velocity loop, so a weak
virtual patient is never weak against gravity and support has nothing to carry. The setting here: the patient
leaves a share `unheld` of their arm's weight on the cuff (they cannot hold it up), a constant downward hand
force `unheld * W` over the run (`[[disturbance]] force_n`; W = 16.3 N, `sim.devices.arm_support_force_n`, the
default 75 kg patient), which support_pct = 100 `unheld` cancels. The tiring patient is `moderate` with
fatigue over a minute (`fatigue_s` = 60 s, `fatigue_floor` = 0.3): its intent fades while the weight stays.

What each patient needs (fixed support, 8 % unheld, K1 800; 40 s runs, the tiring patient over t = 90-150 s
of a 150 s run; touched / balls):

    support %     0     2     3     4     5     6     7     8     9    10   10.5   11    12    14    16    20
    moderate    1/10  4/12 10/15 16/21 31/34 43/43   -  60/60   -  62/62   -     -  45/46 20/22  7/15  5/14
    weak_tremor 1/10    -     -   1/10   -   4/12  5/14 14/19 23/23 20/21  9/15  8/15  6/14  5/14  5/14  5/14
    tiring        -     -     -   2/17   -   4/18    -  28/33   -  31/32   -     -   6/19  2/17   -     -

K1 does not change it (weak_tremor at 8 %: 14/19, 13/18 at K1 = 200, 1600; moderate 61/61, 60/60), so K1 is
held and support is what adapts. Success is not monotone in support: F_g in the admittance (seed 001 eq. 29)
is a velocity bias, and support beyond the unheld weight lifts the hand toward the path's top end, where a
weak patient (0.4 N of intent, 2.5 % of W) cannot bring it back down. moderate needs about 3-5 %; weak_tremor
and the tired patient succeed only in a narrow window, about 8-10 %, and fail on either side of it.

What was wrong (the old settings and result: window 6, support 0-20 % from 0 %, step 0.05, 60 %/min; weak_tremor
never in the band, support at its 20 % maximum, 14 % success; moderate 33 % and tiring 83 % over the last
window):

- The law wound up against its own rate limit (fixed in `controllers.adaptation`): a step was judged on the
  window of balls after it, played while the level still ramped toward its target, so a failing patient's
  target ran ahead of the support applied. weak_tremor's steps: targets 0.28, 0.51, 0.74, 0.91 of the range
  while the applied level was 0.20, 0.40, 0.61, 0.81 - 20 % support before any ball had been played at the
  8-10 % it needs. A step the same way now waits for a window played at the level the last one set.
- A 6-ball window has a resolution of 17 points, wider than the 15-point band: only 5 of 6 lies inside it, so
  the windowed success of a patient held exactly at the right level (P = 0.75-0.8) is in the band a third to
  two fifths of the time, and the law steps on noise. 10 balls (the `[adaptation]` default): 7 and 8 of 10 lie
  in the band.
- A support maximum of 20 %, 2.5 times the weight this patient leaves on the cuff, is support a weak patient
  cannot succeed under (5 of 14 balls at 14, 16 and 20 %), and the staircase, which takes more support to mean
  more success, answers those misses with more. A therapist sets the maximum at about where the arm floats
  (the weight support set by hand until the arm neither sinks nor rises: 8 % here) plus a margin: 10 % (a
  quarter more). Within 0-10 % success rises with support for every profile, which is what an up-down
  staircase needs (Levitt 1971: a monotone psychometric function).
- Starting unsupported (0 %) and returning support only after windows of misses, 4 s each, is slow (40 s per
  step at 10 balls) and its error-proportional return steps overshoot the narrow window. Assist-as-needed
  starts assisted and withdraws the assistance while the patient succeeds (Wolbrecht et al. 2008: the
  forgetting factor decays assistance while errors are small): the session starts at the maximum, 10 %. With
  the window 10 the base step is 0.15 of the range (1.5 points, up to 3 at full success, halved at each
  reversal), and the rate 240 % of the range per minute (24 points/min: a 3-point step is applied over 7.5 s,
  bumpless, in events of 1 % of the range) so that a step is not spent mostly ramping.

None of this loosens a safety limit: the supervisor's limits are as they were, K1 stays at 800 N/m.

Checks: per profile with adaptation, "enters" (the windowed success in the band by ball ENTER_BALLS) and
"stays" (success over the last third of the run's balls within the band widened by NEAR, 60-95 %); a stronger
patient ends with less support than weak_tremor; the tiring patient gets support back (it rises 2+ points
above its lowest after it, and ends above moderate: the end value alone is a snapshot of a staircase that
moves on as success recovers); without adaptation every profile's success over the run is outside the band
(at 0 % and at 10 % held); no safety event. Seeds: the table is seed 2; the same adaptive runs with seeds 3, 4
and 5 (150 s each, measured while choosing these settings) entered the band by ball 52 and stayed at 71-92 %
over the last third (moderate 71-79 %, weak_tremor 76-92 %, tiring 79-89 %). Not reached with other settings
tried on the same seeds 2-5: support up to 12 % (step 0.15) let weak_tremor's staircase pass the top of its
window and run to the maximum on one seed of four (22 % success over the last third); with step 0.10 as well,
support came back to the tiring patient too slowly (27-76 %).

Measured (`exo bench --only adaptation`, 150 s per run, 9 runs on 2 workers, 213 s wall at load average 4-6 on the
2-core machine shared with other work):

    profile      run         balls  success  last third  balls to band  lowest / final support %
    moderate     fixed 0 %     42     12 %      14 %         never            0.0 / 0.0
    moderate     fixed 10 %   259    100 %     100 %         never           10.0 / 10.0
    moderate     adaptive     115     85 %      68 %       46 (38 s)          2.8 / 3.9
    weak_tremor  fixed 0 %     42     12 %      14 %         never            0.0 / 0.0
    weak_tremor  fixed 10 %    78     96 %      96 %            56           10.0 / 10.0
    weak_tremor  adaptive      74     80 %      88 %       22 (41 s)          7.0 / 8.1
    tiring       fixed 0 %     42     12 %      14 %         never            0.0 / 0.0
    tiring       fixed 10 %   126     99 %      98 %         never           10.0 / 10.0
    tiring       adaptive      88     80 %      86 %       36 (31 s)          5.0 / 7.0

K1 800 N/m throughout. All 12 checks hold. Open: success's fall beyond the patient's window is invisible to a
law fed only touched / missed; one that also knew on which side of the ball the hand missed (above it: too
much support) could search a range that is not monotone, and support that acted as a weight compensation
rather than an admittance bias would not lift the hand at all.

Results: benchmarks/results/adaptation.{json,md}.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

from benchmarks.seed000_common import RESULTS, peak_rss_mb, write_results

NAME = "adaptation"
DURATION_S = 150.0
TIMEOUT_S = 4.0
WINDOW = 10
MAX_RATE = 240.0
STEP = 0.15
ARM_WEIGHT_N = 16.3
BAND = (0.70, 0.85)
NEAR = 0.10  # "stays": success over the last third of the balls within the band widened by this
ENTER_BALLS = 60  # "enters": the windowed success lies in the band by this ball
SUPPORT_MAX = 10.0
START_SUPPORT = SUPPORT_MAX  # supported at the start, then withdrawn
K1 = 800.0
PROFILES = {  # name: (profile, overrides, unheld share of the arm's weight)
    "moderate": ("moderate", {}, 0.08),
    "weak_tremor": ("weak_tremor", {}, 0.08),
    "tiring": ("moderate", {"fatigue_s": 60.0, "fatigue_floor": 0.3}, 0.08),
}
RUNS = {  # run: (support % at the start, adapted)
    "fixed 0 %": (0.0, False),
    f"fixed {START_SUPPORT:g} %": (START_SUPPORT, False),
    "adaptive": (START_SUPPORT, True),
}


def scenario(profile: str, support_pct: float, adapt: bool, duration_s: float = DURATION_S) -> dict:
    base, overrides, unheld = PROFILES[profile]
    scn = {
        "device": "motor5",
        "mode": "active",
        "controller": "mfasmc",
        "duration_s": duration_s,
        "seed": 2,
        "trajectory": {"kind": "line"},
        "params": {"K1": K1, "support_pct": support_pct},
        "patient": {"profile": base, **overrides},
        "game": {"ball_timeout_s": TIMEOUT_S},
        "disturbance": [
            {"t_s": 0.0, "duration_s": duration_s, "force_n": [0.0, 0.0, -unheld * ARM_WEIGHT_N]}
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


def _given_back_pct(support_at_ball_pct: list[float]) -> float:
    """How far support rose again after its lowest point (percentage points; the first lowest ball)."""
    s = list(support_at_ball_pct)
    if not s:
        return 0.0
    i = s.index(min(s))
    return float(max(s[i:]) - s[i])


def _inside(r: float | None, widen: float = 0.0) -> bool:
    return r is not None and BAND[0] - widen - 1e-9 <= r <= BAND[1] + widen + 1e-9


def _balls_to_band(outcomes: list[int]) -> int | None:
    for k in range(WINDOW, len(outcomes) + 1):
        if _inside(sum(outcomes[k - WINDOW : k]) / WINDOW):
            return k
    return None


def one(args: tuple[str, str, float]) -> dict:
    from sim.scenario import run_scenario

    profile, run, duration_s = args
    support0, adapt = RUNS[run]
    r = run_scenario(scenario(profile, support0, adapt, duration_s), keep_samples=False)
    outcomes, support_at_ball, t_ball = [], [], []
    support = support0
    for e in r.events:
        if e["kind"] == "params.changed":
            support = e["data"]["changes"].get("support_pct", {}).get("new", support)
        elif e["kind"] in ("game.touch", "game.miss"):
            outcomes.append(1 if e["kind"] == "game.touch" else 0)
            support_at_ball.append(support)
            t_ball.append(e["t_s"])
    n3 = max(1, len(outcomes) // 3)
    last = outcomes[-n3:]
    btb = _balls_to_band(outcomes)
    lowest = min(range(len(support_at_ball)), key=lambda k: support_at_ball[k]) if support_at_ball else None
    return {
        "profile": profile,
        "run": run,
        "adaptation": adapt,
        "balls": len(outcomes),
        "success_rate": sum(outcomes) / len(outcomes) if outcomes else None,
        "last_third_balls": len(last),
        "last_third_success_rate": sum(last) / len(last) if last else None,
        "last_window_success_rate": sum(outcomes[-WINDOW:]) / WINDOW if len(outcomes) >= WINDOW else None,
        "balls_to_band": btb,
        "t_to_band_s": t_ball[btb - 1] if btb is not None else None,
        "start_support_pct": support0,
        "lowest_support_pct": support_at_ball[lowest] if lowest is not None else support0,
        "lowest_support_t_s": t_ball[lowest] if lowest is not None else None,
        "final_support_pct": support,
        "final_K1": K1,
        "support_changes": sum(e["kind"] == "params.changed" for e in r.events),
        "adaptation_steps": sum(e["kind"] == "adaptation" for e in r.events),
        "outcomes": "".join("x" if o else "." for o in outcomes),
        "support_at_ball_pct": support_at_ball,
        "metrics_adaptation": r.metrics.get("adaptation"),
        "safety_events": r.metrics["safety_events"],
        "wall_s": r.wall_s,
    }


def run(write: bool = True, duration_s: float = DURATION_S) -> dict:
    """All profiles and runs, two at a time; `duration_s` shorter for a quick look (written only if asked)."""
    t0 = time.perf_counter()
    jobs = [(p, k, duration_s) for p in PROFILES for k in RUNS]
    with ProcessPoolExecutor(max_workers=2) as pool:
        rows = list(pool.map(one, jobs))
    res = {f"{r['profile']}/{r['run']}": r for r in rows}
    ad = {p: res[f"{p}/adaptive"] for p in PROFILES}
    checks: dict[str, bool] = {}
    for p, r in ad.items():
        checks[f"{p} with adaptation enters the band within {ENTER_BALLS} balls"] = (
            r["balls_to_band"] is not None and r["balls_to_band"] <= ENTER_BALLS
        )
        checks[
            f"{p} with adaptation stays: success over the last third of the balls in "
            f"{100 * (BAND[0] - NEAR):.0f}-{100 * (BAND[1] + NEAR):.0f} %"
        ] = _inside(r["last_third_success_rate"], NEAR)
    checks["a stronger patient (moderate) ends with less support than weak_tremor"] = (
        ad["moderate"]["final_support_pct"] < ad["weak_tremor"]["final_support_pct"]
    )
    checks[
        "the tiring patient gets support back (2+ points above its lowest after it, and ends above moderate)"
    ] = (
        _given_back_pct(ad["tiring"]["support_at_ball_pct"]) >= 2.0
        and ad["tiring"]["final_support_pct"] > ad["moderate"]["final_support_pct"]
    )
    for p in PROFILES:
        checks[
            f"without adaptation {p}'s success is outside the band (support held at 0 and at "
            f"{START_SUPPORT:g} %)"
        ] = all(not _inside(res[f"{p}/{k}"]["success_rate"]) for k, (_, a) in RUNS.items() if not a)
    checks["no safety event in any run"] = all(not r["safety_events"] for r in rows)
    out = {
        "name": NAME,
        "duration_s": duration_s,
        "ball_timeout_s": TIMEOUT_S,
        "window_balls": WINDOW,
        "band": list(BAND),
        "support_pct_range": [0.0, SUPPORT_MAX],
        "start_support_pct": START_SUPPORT,
        "step": STEP,
        "max_rate_per_min": MAX_RATE,
        "enter_within_balls": ENTER_BALLS,
        "stay_near": NEAR,
        "results": res,
        "checks": checks,
        "all_checks_pass": all(checks.values()),
        "peak_rss_mb": peak_rss_mb(),
        "bench_wall_s": time.perf_counter() - t0,
        "load_avg_1min": os.getloadavg()[0],
    }
    if write:
        out["plots"] = [_plot(out)]
    text = _table(out)
    print(text)
    if write:
        write_results(NAME, out, text)
    return out


def _plot(out: dict) -> str:
    """adaptation.png: per profile, the success over the last WINDOW balls against the band, and the support in
    force at each ball, adapted and held fixed; returns the file's name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(PROFILES), 1, figsize=(8, 2.6 * len(PROFILES)), sharex=True)
    for ax, p in zip(axes, PROFILES, strict=True):
        ax.axhspan(100 * BAND[0], 100 * BAND[1], color="tab:green", alpha=0.15, label="target band")
        for run, style in zip(RUNS, (":", "--", "-"), strict=True):
            r = out["results"][f"{p}/{run}"]
            o = [1 if c == "x" else 0 for c in r["outcomes"]]
            win = [100 * sum(o[k - WINDOW : k]) / WINDOW for k in range(WINDOW, len(o) + 1)]
            ax.plot(range(WINDOW, len(o) + 1), win, style, color="tab:blue", label=f"success, {run}")
        ax.set_ylim(-5, 105)
        ax.set_ylabel(f"{p}\nsuccess over {WINDOW} balls (%)")
        ax2 = ax.twinx()
        sup = out["results"][f"{p}/adaptive"]["support_at_ball_pct"]
        ax2.step(range(1, len(sup) + 1), sup, where="post", color="tab:orange", label="support, adaptive")
        ax2.set_ylim(-0.5, SUPPORT_MAX * 1.1)
        ax2.set_ylabel("arm support (%)", color="tab:orange")
    axes[0].legend(loc="lower right", fontsize=7)
    axes[-1].set_xlabel("ball")
    fig.suptitle(
        f"Assist-as-needed on motor5: success against the {100 * BAND[0]:.0f}-{100 * BAND[1]:.0f} % band",
        fontsize=10,
    )
    fig.tight_layout()
    name = "adaptation.png"
    RESULTS.mkdir(parents=True, exist_ok=True)
    fig.savefig(RESULTS / name, dpi=90)
    plt.close(fig)
    return name


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def _table(out: dict) -> str:
    lines = [
        f"## Assist-as-needed on motor5 (active, {out['duration_s']:g} s, ball time limit "
        f"{out['ball_timeout_s']:g} s, band {_pct(out['band'][0])}-{_pct(out['band'][1])}, window "
        f"{out['window_balls']} balls, support {out['support_pct_range'][0]:g}-{out['support_pct_range'][1]:g} "
        f"%, step {out['step']:g}, at most {out['max_rate_per_min']:g} % of the range per minute)",
        "",
        "| profile | unheld arm weight | run | balls | success (run) | success (last third) | balls to band "
        "| lowest support % | final support % | final K1 (N/m) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in out["results"].values():
        unheld = PROFILES[r["profile"]][2]
        btb = "never" if r["balls_to_band"] is None else f"{r['balls_to_band']} ({r['t_to_band_s']:.0f} s)"
        lines.append(
            f"| {r['profile']} | {100 * unheld:.0f} % | {r['run']} | {r['balls']} | {_pct(r['success_rate'])} | "
            f"{_pct(r['last_third_success_rate'])} of {r['last_third_balls']} | {btb} | "
            f"{r['lowest_support_pct']:.1f} | {r['final_support_pct']:.1f} | {r['final_K1']:.0f} |"
        )
    lines += ["", "Balls per adaptive run (x touched, . missed):", ""]
    lines += [f"    {p:12s} {out['results'][f'{p}/adaptive']['outcomes']}" for p in PROFILES]
    lines += ["", "| check | holds |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else '**no**'} |" for k, v in out["checks"].items()]
    lines.append(
        f"\npeak RSS {out['peak_rss_mb']:.0f} MB, whole benchmark {out['bench_wall_s']:.1f} s wall "
        f"(2 workers, load average {out['load_avg_1min']:.1f} at the end)"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    run()
