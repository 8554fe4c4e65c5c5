"""The ``moe-demo`` command line.

Exit status: 0 on success, 2 on bad input (a malformed scenario, a missing file), with one
line on stderr naming the file, the key and what was expected.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from demo.config import ConfigError

EXIT_BAD_INPUT = 2


def _cmd_check(args: argparse.Namespace) -> int:
    from demo.scenario import load_scenario

    for path in args.scenarios:
        scenario = load_scenario(path)
        print(f"{path}: ok ({scenario.name}, {scenario.episodes} episodes, seed {scenario.seed})")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from demo.controller_checks import bench_control

    if args.what != "control":
        raise ConfigError("moe-demo bench", args.what, "unknown benchmark; valid: control")
    figures = bench_control(steps=args.steps)
    if args.json:
        print(json.dumps(figures))
    else:
        for name, value in figures.items():
            print(f"{name:>24}: {value:,.3f}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from demo.controller_checks import compliance, make_sim, static_hold, track_minimum_jerk

    print("Panda under Cartesian impedance control (PyBullet, 1 kHz physics and control)")
    hold = static_hold(make_sim(), duration=5.0)
    print(
        f"  static hold 5 s      : max error {hold.max_position_error * 1e3:.3f} mm, "
        f"{hold.max_orientation_error:.5f} rad"
    )
    track = track_minimum_jerk(make_sim())
    print(
        f"  0.3 m in 1.5 s       : RMS {track.rms_error * 1e3:.2f} mm, "
        f"max {track.max_error * 1e3:.2f} mm, final {track.final_error * 1e3:.2f} mm"
    )
    comp = compliance(make_sim())
    print(
        f"  20 N push along x    : {comp.displacement * 1e3:.2f} mm "
        f"(F/K = {comp.expected * 1e3:.2f} mm), "
        f"{comp.residual_after_release * 1e3:.3f} mm after release"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="moe-demo",
        description="Closed-loop multimodal anomaly detection on a simulated Franka Panda.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    check = sub.add_parser("check", help="validate scenario files")
    check.add_argument("scenarios", nargs="+", help="scenario YAML files")
    check.set_defaults(func=_cmd_check)

    bench = sub.add_parser("bench", help="performance figures, measured side by side")
    bench.add_argument("what", nargs="?", default="control", help="benchmark (control)")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument("--steps", type=int, default=5000, help="physics steps per measurement")
    bench.set_defaults(func=_cmd_bench)

    demo = sub.add_parser("demo", help="the end-to-end demonstration")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as err:
        print(f"moe-demo: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("moe-demo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
