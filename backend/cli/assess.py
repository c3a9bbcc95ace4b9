"""`exo assess --device DEV --protocol rom|workspace|reaching --patient PROFILE [--seed N] [--json]
[--figure PATH]`: one robotic assessment offline on a virtual patient (DESIGN section 6; sim.assess: an
assessment session run in the session core as fast as it goes, the same as a live one of the same settings).

Prints a short summary, or with `--json` one JSON object `{"protocol", "device", "results": {...},
"trials": [...], ...}`. `--figure PATH` (workspace) writes a PNG of the reach hulls against the device's
workspace. Exit status: 0 done, 1 the run ended early (a safety trip or a plant error), 2 bad arguments (the
message names the argument).
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["register", "main"]

PROTOCOLS = ("rom", "workspace", "reaching")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "assess",
        help="run one robotic assessment offline on a virtual patient",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--device", required=True, help="pam3 | motor5 | motor3")
    p.add_argument("--protocol", required=True, choices=PROTOCOLS, help="rom | workspace | reaching")
    p.add_argument(
        "--patient", required=True, metavar="PROFILE", help="virtual patient profile (sim.patient)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the patient, plant and protocol (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--figure", metavar="PATH", help="workspace: write the workspace figure (PNG) there")
    p.set_defaults(func=main)


def _f(v) -> str:
    return "-" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)


def main(args: argparse.Namespace) -> int:
    from sim.assess import AssessmentError, run_assessment

    try:
        out = run_assessment(args.device, args.protocol, args.patient, seed=args.seed, figure=args.figure)
    except AssessmentError as exc:
        print(f"exo assess: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out.to_json(), allow_nan=False))
    else:
        r = out.results
        print(
            f"{out.protocol} on {out.device}, patient {out.patient} (seed {out.seed}): {len(out.trials)} trials, "
            f"{out.simulated_s:.1f} s simulated in {out.wall_s:.1f} s"
        )
        if not out.results:
            print("  nothing measured: the run ended before the protocol began")
        elif out.protocol == "rom":
            for t in out.trials:
                print(
                    f"  {t['joint']:20s} {t['min_deg']:7.1f} .. {t['max_deg']:7.1f} deg  ROM {t['rom_deg']:6.1f} deg"
                    f"  (device {t['device_min_deg']:.1f} .. {t['device_max_deg']:.1f})"
                )
        elif out.protocol == "workspace":
            print(
                f"  area {_f(r['area_m2'])} m^2, volume {_f(r['volume_m3'])} m^3 (device: "
                f"{_f(r['device_area_m2'])} m^2 at the centre's height, {_f(r['device_volume_m3'])} m^3)"
            )
            for t in out.trials:
                print(f"  {t['direction']:8s} reach {t['reach_m']:.3f} m  limited by {t['limited_by']}")
            if out.figure:
                print(f"  figure: {out.figure}")
        else:
            print(f"  targets reached {r['targets_reached']} / {r['trials']}")
            for k in (
                "reaction_time_s",
                "movement_time_s",
                "path_length_ratio",
                "peak_speed_m_s",
                "initial_direction_error_deg",
                "sparc",
            ):
                s = r[k]
                print(f"  {k:28s} median {_f(s['median'])}  IQR [{_f(s['iqr'][0])}, {_f(s['iqr'][1])}]")
        for e in out.safety_events[:5]:
            print(f"  safety {e['t_s']:.2f} s {e['kind']}: {e['cause']}")
    return 0 if out.completed else 1
