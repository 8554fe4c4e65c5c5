"""``moe-demo suite`` and ``moe-demo sweep``: many scenarios and episodes in worker processes,
one JSON line per finished episode, and a grid over scenario fields run as a suite."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from demo.analysis.report import fault_table, outcome_table, prevention_table
from demo.analysis.summary import suite_table
from demo.batch.suite import plan_jobs
from demo.batch.sweep import format_sweep, grid, plan_sweep, plot_sweep
from demo.cli.common import (
    add_batch,
    add_first_episode,
    add_json,
    add_models,
    add_policy,
    judge_goals,
    models_override,
    print_goals,
    results_file,
    run_unfinished,
    summaries_json,
)
from demo.config.scenario import SCENARIOS_DIR
from demo.errors import UserError
from demo.run.options import RunOptions
from demo.run.records import read_records


def _default_scenarios() -> list[str]:
    """Every shipped scenario of the trained variations (``scenarios/TASK/*.yaml``)."""
    return sorted(str(p) for p in SCENARIOS_DIR.glob("*/*.yaml") if p.parent.name not in ("tasks",))


def _suite(args: argparse.Namespace) -> int:
    paths = args.paths or _default_scenarios()
    results = results_file(args)
    options = RunOptions(
        log_dir=Path(args.out) / "logs",
        log_frames=args.log_frames,
        oracle_latency=args.oracle_latency,
        ponr=args.ponr,
    )
    jobs = plan_jobs(
        paths,
        args.episodes,
        args.policy,
        options,
        split=args.split,
        overrides=models_override(args),
        first_episode=args.first_episode,
    )
    run_unfinished(jobs, results, args)
    planned = {(j.scenario_path, j.split) for j in jobs}
    records = [r for r in read_records(results) if (r.scenario_path, r.split) in planned]
    table = suite_table(records)
    verdicts = judge_goals(sorted({path for path, _ in planned}), table)
    if args.json:
        print(json.dumps(summaries_json(table, verdicts)))
    else:
        splits = ", ".join(sorted({split for _, split in planned}))
        print(prevention_table(table))
        print(f"\nTask outcomes\n{outcome_table(table)}")
        faults = fault_table(table)
        if faults is not None:
            print(f"\nSensor faults\n{faults}")
        print(f"results: {results} ({splits} split)")
    print_goals([v for judged in verdicts.values() for v in judged], args.json)
    return 0


def _sweep(args: argparse.Namespace) -> int:
    if not args.set:
        raise UserError("sweep: name at least one --set KEY=V1,V2,...")
    results = results_file(args)
    points = grid(args.set)
    jobs = plan_sweep(
        args.scenarios,
        points,
        args.episodes,
        args.policy,
        str(Path(args.out) / "logs"),
        args.split,
        first_episode=args.first_episode,
    )
    print(f"{len(points)} grid points", file=sys.stderr)
    run_unfinished(jobs, results, args)
    keys = {j.key for j in jobs}
    rows = suite_table([r for r in read_records(results) if r.key in keys])
    png = plot_sweep(rows, results.with_suffix(".png"))
    if args.json:
        print(json.dumps([r.to_json() for r in rows]))
    else:
        print(format_sweep(rows))
        print(f"results: {results}\npicture: {png}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    suite = sub.add_parser("suite", help="many scenarios in parallel, results as JSON lines")
    suite.add_argument("paths", nargs="*", help="scenario files (default: all trained ones)")
    suite.add_argument("--episodes", type=int, help="episodes per scenario")
    add_first_episode(suite)
    add_policy(suite, several=True)
    add_batch(suite, "out/suite.jsonl")
    add_json(suite, "the table")
    add_models(suite)
    suite.add_argument(
        "--oracle-latency",
        type=float,
        metavar="S",
        help="also run each episode with the oracle alone, S s after the ground-truth onset "
        "(0: the best any detector could do); the table adds its prevention and the MoE's "
        "fraction of it",
    )
    suite.add_argument(
        "--ponr",
        action="store_true",
        help="also find each harm-bound episode's point of no return (the latest decision that "
        "still prevents) and the MoE's margin against it; the table adds both",
    )
    suite.add_argument(
        "--log-frames",
        action="store_true",
        help="keep the monitor's frames in each log, for moe-demo replay (default off)",
    )
    suite.set_defaults(func=_suite)

    sweep = sub.add_parser("sweep", help="a grid over scenario fields, run as a suite")
    sweep.add_argument("scenarios", nargs="+", help="scenario files")
    sweep.add_argument(
        "--set",
        action="append",
        metavar="KEY=V1,V2",
        help="a field by its dotted path and the values to try (repeat for a grid)",
    )
    sweep.add_argument("--episodes", type=int, help="episodes per scenario and grid point")
    add_first_episode(sweep)
    add_policy(sweep)
    add_batch(sweep, "out/sweep.jsonl")
    add_json(sweep, "the table")
    sweep.set_defaults(func=_sweep)
