"""What several commands share: argument helpers, results files, goals and the exit status.

Every command module registers its subcommands with ``register(subparsers)``, each with a
``func(args) -> int`` default (:mod:`demo.cli.main` dispatches on it).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from demo.analysis.expectations import Verdict, judge, unmet_text
from demo.analysis.summary import ScenarioSummary
from demo.batch.suite import Job, done_keys, run_jobs
from demo.batch.sweep import grid
from demo.config.scenario import Overrides, load_scenario
from demo.config.seeds import SPLITS
from demo.errors import UserError
from detectors.shipped import shipped_dir, shipped_path
from skills.supervisor import POLICIES


def add_json(parser: argparse.ArgumentParser, what: str = "the result") -> None:
    """``--json``: print ``what`` as JSON on stdout instead of tables."""
    parser.add_argument("--json", action="store_true", help=f"print {what} as JSON")


def add_workers(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes (default: one per core)",
    )


def add_quiet(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_split(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--split",
        choices=SPLITS,
        help="seed stream: dev (tuning may look at it) or test (reported figures); "
        "default: the scenario file's (dev)",
    )


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= 0")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def add_models(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--models",
        help="model directory to run with instead of the scenario's (e.g. one moe-demo "
        "adapt wrote, or a shipped one by its name)",
    )


def models_override(args: argparse.Namespace) -> Overrides:
    """``--models DIR`` as a scenario override (as given: the records name it so; workers
    share this working directory). DIR is a directory, else a shipped one by its name
    (``pouring``, ``realistic/pouring``), as a scenario's ``models`` key names it."""
    if not getattr(args, "models", None):
        return ()
    if not Path(args.models).is_dir() and not shipped_path("models", args.models).is_dir():
        raise UserError(
            f"--models {args.models}: no such model directory, nor a shipped one "
            f"({shipped_dir('models')})"
        )
    return (("models", str(args.models)),)


def add_first_episode(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--first-episode",
        type=non_negative_int,
        default=0,
        metavar="K",
        help="start at episode K of the seed stream (default 0): a range not run before gives "
        "figures on seeds nobody looked at",
    )


def policy_list(text: str) -> tuple[str, ...]:
    """``--policy retreat,recover``: supervisor policies, each one of skills.supervisor's."""
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in POLICIES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown policy {', '.join(unknown) or repr(text)}; valid: {', '.join(POLICIES)}"
        )
    return names


def add_policy(parser: argparse.ArgumentParser, several: bool = False) -> None:
    if several:
        parser.add_argument(
            "--policy",
            type=policy_list,
            help="override the supervisor policy; several, comma-separated (e.g. "
            "retreat,recover), run each episode under each beside the same open-loop twin",
        )
    else:
        parser.add_argument(
            "--policy", choices=tuple(POLICIES), help="override the supervisor policy"
        )


def add_batch(parser: argparse.ArgumentParser, results: str) -> None:
    """What a suite and a sweep share: workers, results file, resume, backend, logs."""
    add_workers(parser)
    parser.add_argument("--results", default=results, help="JSON-lines results file")
    parser.add_argument("--resume", action="store_true", help="skip episodes already done")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--out", default="out", help="directory for episode logs")
    add_split(parser)
    add_quiet(parser)


def results_file(args: argparse.Namespace) -> Path:
    """The suite's (or sweep's) results file; an existing one only with ``--resume``."""
    results = Path(args.results)
    if results.exists() and not args.resume:
        raise UserError(f"{results} exists: pass --resume to continue it, or --results NEW.jsonl")
    return results


def run_unfinished(jobs: Sequence[Job], results: Path, args: argparse.Namespace) -> None:
    """Run the jobs not yet in ``results`` (with ``--resume``), appending each as it ends."""
    done = done_keys(results) if args.resume else set()
    todo = [j for j in jobs if j.key not in done]
    print(
        f"{len(todo)} of {len(jobs)} episodes to run ({len(jobs) - len(todo)} already in "
        f"{results}), {args.workers} workers",
        file=sys.stderr,
    )
    for _ in run_jobs(todo, results, args.workers, progress=not args.quiet, backend=args.backend):
        pass


def judge_goals(
    paths: Sequence[str], summaries: Sequence[ScenarioSummary]
) -> dict[tuple[str, str | None], list[Verdict]]:
    """Every stated goal of the scenario files against their rows of the table, by (scenario,
    policy). The goals were set for the scenario's own policy: rows of other policies
    (``--policy``) are not judged."""
    rows = {(s.scenario, s.policy): s for s in summaries}
    verdicts = {}
    for path in paths:
        scenario = load_scenario(path)
        key = (scenario.name, scenario.supervisor.type)
        if key in rows:
            verdicts[key] = judge(scenario.expect, rows[key])
    return verdicts


def summaries_json(
    summaries: Sequence[ScenarioSummary], verdicts: dict[tuple[str, str | None], list[Verdict]]
) -> list[dict]:
    """The table as JSON: each row with its verdicts under ``expect`` where it was judged."""
    out = []
    for s in summaries:
        row = s.to_json()
        judged = verdicts.get((s.scenario, s.policy))
        if judged is not None:
            row["expect"] = [v.to_json() for v in judged]
        out.append(row)
    return out


def print_goals(verdicts: Sequence[Verdict], as_json: bool) -> None:
    """The goals not met, after the table (on stderr when stdout carries JSON)."""
    report = unmet_text(verdicts)
    if report:
        print(report, file=sys.stderr if as_json else sys.stdout)


def single_overrides(sets: list[str] | None) -> Overrides:
    """``--set KEY=VALUE`` options with one value each: the sweep's grid of one point."""
    points = grid(sets or [])
    if len(points) != 1:
        raise UserError(
            f"--set {' '.join(sets or [])!r}: one value per key here, not a grid of "
            f"{len(points)} points (a grid: moe-demo sweep)"
        )
    return points[0]
