"""``moe-demo eval``: the paper's Table I on a held-out open-loop evaluation set."""

from __future__ import annotations

import argparse
import json

from demo.analysis.table_one import format_table
from demo.batch.evaluation import evaluate
from demo.cli.common import (
    add_json,
    add_models,
    add_quiet,
    add_split,
    add_workers,
    models_override,
    single_overrides,
)
from demo.errors import UserError


def _eval(args: argparse.Namespace) -> int:
    split = args.split or "dev"
    if args.first_episode < 0 or args.scale < 1:
        raise UserError(
            f"eval: --first-episode must be >= 0 and --scale >= 1 (got {args.first_episode}, "
            f"{args.scale})"
        )
    result = evaluate(
        args.task,
        workers=args.workers,
        progress=not args.quiet,
        split=split,
        first_episode=args.first_episode,
        scale=args.scale,
        overrides=single_overrides(args.set) + models_override(args),
    )
    print(json.dumps(result) if args.json else format_table(result))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    ev = sub.add_parser("eval", help="the paper's Table I on a held-out evaluation set")
    ev.add_argument("task", help="task name")
    add_workers(ev)
    add_json(ev, "one JSON object")
    add_split(ev)
    ev.add_argument(
        "--first-episode",
        type=int,
        default=0,
        help="first episode of each scenario (another evaluation set of the same composition)",
    )
    ev.add_argument(
        "--scale", type=int, default=1, help="episodes per scenario times this (default 1)"
    )
    ev.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="set a field of every scenario by its dotted path, e.g. rates.monitor_hz=40 "
        "(repeatable): Table I of another setting on the same episodes",
    )
    add_models(ev)
    add_quiet(ev)
    ev.set_defaults(func=_eval)
