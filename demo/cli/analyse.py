"""``moe-demo facts``, ``replay``, ``ood`` and ``plot``: what recorded runs show."""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

from demo.analysis.facts import format_facts
from demo.analysis.ood import ood_summary, ood_table
from demo.analysis.replay import replay
from demo.cli.common import add_json
from demo.errors import UserError
from demo.media.plots import plot_episode
from demo.run.records import read_records


def _facts(args: argparse.Namespace) -> int:
    results = Path(args.results)
    if not results.is_file():
        what = "a directory, not a results file" if results.is_dir() else "no such results file"
        raise UserError(f"{results}: {what} (moe-demo suite --results writes one)")
    by_scenario = defaultdict(list)
    for record in read_records(results):
        if not record.crashed and (not args.scenario or record.scenario in args.scenario):
            by_scenario[record.scenario].append(record.pair)
    print(format_facts(by_scenario))
    return 0


def _replay(args: argparse.Namespace) -> int:
    reports = [replay(path, args.models) for path in args.episodes]
    for report in reports:
        print(json.dumps(report.to_json()) if args.json else report.text())
    return 1 if any(r.total for r in reports) else 0


def _ood(args: argparse.Namespace) -> int:
    paths = []
    for name in args.logs:
        path = Path(name)
        if path.is_dir():
            paths += sorted(path.glob("*.npz"))
        elif path.exists():
            paths.append(path)
        else:
            raise UserError(f"{path}: no such log file or directory")
    rows = ood_summary(paths)
    if not rows:
        raise UserError("no closed-loop episode logs (SCENARIO[_test]_epNNN_POLICY.npz) among them")
    print(json.dumps(rows) if args.json else ood_table(rows))
    return 0


def _plot(args: argparse.Namespace) -> int:
    path = Path(args.episode)
    if not path.is_file():
        raise UserError(f"{path}: no such episode log (moe-demo run writes them under out/)")
    print(plot_episode(path, Path(args.out) if args.out else None))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    facts = sub.add_parser("facts", help="per-scenario details behind a suite's table")
    facts.add_argument("results", help="a suite's JSON-lines results file")
    facts.add_argument("--scenario", nargs="*", help="only these scenario names")
    facts.set_defaults(func=_facts)

    rep = sub.add_parser(
        "replay",
        help="run the monitor offline over recorded episodes; exit 1 if a decision differs",
    )
    rep.add_argument("episodes", nargs="+", help="episode logs (.npz) recorded with frames")
    rep.add_argument("--models", help="model directory (default: the one the run used)")
    add_json(rep, "one JSON object per log")
    rep.set_defaults(func=_replay)

    ood = sub.add_parser(
        "ood", help="per scenario, how unfamiliar the VLM found the frames, and who decided"
    )
    ood.add_argument("logs", nargs="+", help="episode logs (.npz) or directories of them")
    add_json(ood, "the rows")
    ood.set_defaults(func=_ood)

    plot = sub.add_parser("plot", help="Fig. 3-style picture of an episode log")
    plot.add_argument("episode", help="episode log (.npz)")
    plot.add_argument("--out", help="PNG path (default: beside the log)")
    plot.set_defaults(func=_plot)
