"""``moe-demo bounds`` and ``moe-demo ponr``: how close the MoE comes to a perfect detector."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TextIO

from demo.bounds.oracle_bounds import bounds_table, moe_points, oracle_curves, plot_bounds
from demo.bounds.ponr import ponr_summary, scenario_ponr
from demo.bounds.ponr_report import episode_table, plot_ponr, read_rows, summary_table
from demo.cli.common import add_first_episode, add_json, add_quiet, add_split, add_workers
from demo.config.scenario import Scenario, load_scenario
from demo.errors import UserError
from demo.run.records import read_records


def _bounds(args: argparse.Namespace) -> int:
    files = {"--sweep": Path(args.sweep), "--suite": Path(args.suite)}
    for flag, path in files.items():
        if not path.exists():
            raise UserError(f"{flag} {path}: no such results file")
    curves = oracle_curves(list(read_records(files["--sweep"])))
    points = moe_points(list(read_records(files["--suite"])))
    if not curves:
        raise UserError(
            f"--sweep {files['--sweep']}: no grid point sets monitor.oracle.latency "
            "(moe-demo sweep ... --set monitor.oracle.latency=0,0.25,...)"
        )
    png = plot_bounds(curves, points, Path(args.out))
    if args.json:
        print(json.dumps({"oracle": curves, "moe": points}))
    else:
        print(bounds_table(curves, points))
        print(f"picture: {png}")
    return 0


def _scenario_rows(
    args: argparse.Namespace, path: str, scenario: Scenario, done: list[dict], out: TextIO | None
) -> tuple[str, list[dict]]:
    """One scenario's rows: those already in the results file, the rest run now (each
    appended to ``out`` as it finishes, so an interruption keeps them)."""
    split = args.split or scenario.split
    n = args.episodes or scenario.episodes
    wanted = range(args.first_episode, args.first_episode + n)
    have = {
        r["episode"]: r
        for r in done
        if r.get("scenario") == scenario.name and r.get("split") == split
    }
    rows = [have[e] for e in wanted if e in have]
    todo = [e for e in wanted if e not in have]
    for row in scenario_ponr(path, todo, split, args.workers, not args.quiet):
        row = {"scenario": scenario.name, "split": split, **row}
        rows.append(row)
        if out is not None:
            out.write(json.dumps(row) + "\n")
            out.flush()
    rows.sort(key=lambda r: r["episode"])
    return split, rows


def _ponr(args: argparse.Namespace) -> int:
    scenarios = [load_scenario(p) for p in args.scenarios]  # every file valid before any run
    done = read_rows(args.results) if args.results else []
    out = open(args.results, "a") if args.results else None  # noqa: SIM115 (kept open)
    results = []
    try:
        for path, scenario in zip(args.scenarios, scenarios, strict=True):
            split, rows = _scenario_rows(args, path, scenario, done, out)
            results.append((scenario.name, split, rows, ponr_summary(rows)))
    finally:
        if out is not None:
            out.close()
    if args.json:
        print(json.dumps([
            {"scenario": name, "split": split, "episodes": rows, "summary": summary}
            for name, split, rows, summary in results
        ]))  # fmt: skip
        return 0
    for name, split, rows, _ in results:
        print(f"{name}, {split} split: point of no return per episode (s)")
        print(episode_table(rows) + "\n")
    print(summary_table([(name, summary) for name, _, _, summary in results]))
    if args.plot:
        print(f"picture: {plot_ponr([(n, rows) for n, _, rows, _ in results], Path(args.plot))}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    bounds = sub.add_parser(
        "bounds", help="the oracle's prevention against its latency, beside the MoE's"
    )
    bounds.add_argument(
        "--sweep", required=True, help="results of an oracle sweep over monitor.oracle.latency"
    )
    bounds.add_argument(
        "--suite", required=True, help="results of a suite of the MoE with --oracle-latency 0"
    )
    bounds.add_argument("--out", default="out/bounds.png", help="the picture (PNG)")
    add_json(bounds, "the figures")
    bounds.set_defaults(func=_bounds)

    ponr = sub.add_parser(
        "ponr", help="the point of no return of each episode, and the MoE's margin against it"
    )
    ponr.add_argument("scenarios", nargs="+", help="scenario YAML files (anomaly scenarios)")
    ponr.add_argument("--episodes", type=int, help="episodes (default: the scenario's)")
    add_first_episode(ponr)
    ponr.add_argument(
        "--results",
        metavar="FILE",
        help="append one JSON line per finished episode; episodes already there are not rerun",
    )
    ponr.add_argument(
        "--plot", metavar="PNG", help="also draw each scenario's read-off oracle curve and the MoE"
    )
    add_workers(ponr)
    add_split(ponr)
    add_json(ponr, "one JSON object")
    add_quiet(ponr)
    ponr.set_defaults(func=_ponr)
