"""``moe-demo train`` and ``moe-demo calibration``: a task's models from simulation, and how
well calibrated its experts are."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from demo.analysis.calibration import calibration_table, load_calibration, plot_calibration
from demo.cli.common import add_json, add_quiet, add_workers, positive_int
from demo.config.scenario import nominal_scenario
from demo.errors import UserError
from demo.run.models import models_dir
from demo.training.adapt import adapt_task
from demo.training.adapt_logs import adapt_from_logs
from demo.training.pipeline import train_task, write_taught_only


def _train(args: argparse.Namespace) -> int:
    if args.taught_only:
        path = write_taught_only(
            args.task,
            workers=args.workers,
            progress=not args.quiet,
            out_dir=Path(args.out) if args.out else None,
        )
        print(f"taught data written to {path}")
        return 0
    report = train_task(
        args.task,
        workers=args.workers,
        progress=not args.quiet,
        out_dir=Path(args.out) if args.out else None,
        vlm=not args.no_vlm,
        dataset=Path(args.dataset) if args.dataset else None,
    )
    print(f"models written to {report.directory} in {report.provenance['wall_seconds']:.0f} s")
    return 0


def _adapt(args: argparse.Namespace) -> int:
    if args.logs:
        if args.runs is not None:
            raise UserError("--runs counts simulated runs of --scenario; --logs teaches every log")
        report = adapt_from_logs(
            args.task, args.logs, Path(args.out), models=args.models, keep_vlm=args.keep_vlm
        )
    else:
        report = adapt_task(
            args.task,
            args.scenario,
            5 if args.runs is None else args.runs,
            Path(args.out),
            workers=args.workers,
            progress=not args.quiet,
            models=args.models,
            keep_vlm=args.keep_vlm,
        )
    kept = sum(r.success for r in report.runs)
    print(f"models written to {report.directory} ({kept} of {len(report.runs)} runs taught)")
    return 0


def _calibration(args: argparse.Namespace) -> int:
    directory = (
        Path(args.models)
        if args.models
        else models_dir(args.task, nominal_scenario(args.task).models)
    )
    try:
        data = load_calibration(directory)
    except FileNotFoundError as err:
        raise UserError(str(err)) from None
    if args.json:
        print(json.dumps(data))
        return 0
    print(calibration_table(data))
    out = Path(args.out or f"out/calibration_{args.task}.png")
    print(f"picture: {plot_calibration(data, out, title=f'{args.task}: held-out episodes')}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    train = sub.add_parser("train", help="train a task's DMPs, GMR and VLM from simulation")
    train.add_argument("task", help="task name (scenarios/tasks/TASK.yaml)")
    add_workers(train)
    train.add_argument("--out", help="model directory (default models/TASK)")
    train.add_argument("--no-vlm", action="store_true", help="only DMPs and GMR")
    train.add_argument(
        "--dataset",
        help="the VLM data file: read if it exists, else simulated and written there (.npz)",
    )
    train.add_argument(
        "--taught-only",
        action="store_true",
        help="only taught.npz (the GMR's executions and the anomalies' start contexts) for a "
        "model directory trained without one; its other files are kept",
    )
    add_quiet(train)
    train.set_defaults(func=_train)

    adapt = sub.add_parser(
        "adapt",
        help="teach a task's models a new setup from a few nominal runs of it, simulated "
        "or recorded by your own executor",
    )
    adapt.add_argument("task", help="task name (the scenario's task)")
    source = adapt.add_mutually_exclusive_group(required=True)
    source.add_argument("--scenario", help="the new setup's scenario file, run here")
    source.add_argument(
        "--logs",
        nargs="+",
        metavar="LOG",
        help="episode logs (.npz, or directories of them) of nominal runs your executor "
        "recorded (RecordEpisodes, moe-demo run); those not nominal are left out",
    )
    adapt.add_argument(
        "--runs", type=positive_int, help="nominal runs of --scenario to teach (default 5)"
    )
    adapt.add_argument(
        "--models",
        help="the model directory to adapt (default: the scenario's, else the shipped one)",
    )
    adapt.add_argument("--out", required=True, help="the adapted model directory")
    adapt.add_argument(
        "--keep-vlm",
        action="store_true",
        help="adapt the GMR alone and leave the VLM as it is (a change the camera does not "
        "see: a wrist's error)",
    )
    add_workers(adapt)
    add_quiet(adapt)
    adapt.set_defaults(func=_adapt)

    calibration = sub.add_parser(
        "calibration", help="the experts' reliability diagrams and ECEs, before and after"
    )
    calibration.add_argument("task", help="task name (scenarios/tasks/TASK.yaml)")
    calibration.add_argument("--models", help="model directory (default models/TASK)")
    calibration.add_argument("--out", help="the picture (default out/calibration_TASK.png)")
    add_json(calibration, "the record")
    calibration.set_defaults(func=_calibration)
