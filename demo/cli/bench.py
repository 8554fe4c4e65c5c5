"""``moe-demo bench`` and ``moe-demo controller``: speed figures measured side by side, and the
impedance controller's hold, tracking and compliance."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from demo.bench.benchmarks import BenchSizes, check_measured, print_bench, run_bench
from demo.bench.controller_checks import compliance, make_sim, static_hold, track_minimum_jerk
from demo.bench.scaling import write_page
from demo.cli.common import add_json
from demo.errors import UserError


def _bench(args: argparse.Namespace) -> int:
    if args.from_file or args.page:
        return _scaling_page(args)
    sizes = BenchSizes(
        repeats=args.repeats, episode_seconds=args.seconds, suite_episodes=args.suite_episodes
    )
    print_bench(run_bench(args.what, args.scenario, sizes), args.json)
    return 0


def _scaling_page(args: argparse.Namespace) -> int:
    """``bench scaling --from FILE --page PAGE``: the page's scaling table from a results file."""
    if args.what != "scaling" or not (args.from_file and args.page):
        raise UserError("--from and --page go together, with `bench scaling`")
    path = Path(args.from_file)
    try:
        figures = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise UserError(f"{path}: unreadable scaling results ({err})") from None
    write_page(check_measured(figures, "scaling"), str(path), Path(args.page))
    print(f"wrote the scaling table of {path} into {args.page}")
    return 0


def _controller(args: argparse.Namespace) -> int:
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


def register(sub: argparse._SubParsersAction) -> None:
    bench = sub.add_parser("bench", help="performance figures, measured side by side")
    bench.add_argument(
        "what",
        nargs="?",
        default="all",
        help="all (default), control, closed_loop, frame, busy, suite, scaling, profile or env",
    )
    add_json(bench, "one JSON object")
    bench.add_argument(
        "--scenario",
        default="pouring/nominal.yaml",
        help="scenario for the closed-loop and suite figures",
    )
    bench.add_argument(
        "--suite-episodes", type=int, default=4, help="episodes per suite-throughput measurement"
    )
    bench.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="interleaved repeats of each compared pair (ratios: median and spread)",
    )
    bench.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="simulated seconds per timed episode, for a quick look (default: whole episodes)",
    )
    bench.add_argument(
        "--from",
        dest="from_file",
        help="scaling: read the figures from this results file instead of measuring",
    )
    bench.add_argument(
        "--page", help="scaling: put the table into this page's scaling block (with --from)"
    )
    bench.set_defaults(func=_bench)

    controller = sub.add_parser("controller", help="figures of the impedance controller")
    controller.set_defaults(func=_controller)
