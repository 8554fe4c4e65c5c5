"""``moe-demo run`` and ``moe-demo demo``: a scenario closed loop beside its open-loop twins,
and the end-to-end demonstration that ``make demo`` runs."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from demo.analysis.expectations import judge
from demo.analysis.report import outcome_table, prevention_table, rate_text
from demo.analysis.summary import ScenarioSummary, suite_table, summarize
from demo.batch.suite import plan_jobs, run_jobs
from demo.cli.common import (
    add_json,
    add_models,
    add_policy,
    add_split,
    add_workers,
    models_override,
    print_goals,
)
from demo.config.scenario import SCENARIOS_DIR
from demo.media.plots import plot_episode
from demo.media.video import write_video
from demo.run.options import RunOptions
from demo.run.presentation import FPS
from demo.run.rollout import load_inputs
from demo.run.runner import run_pair, run_scenario

# The supervisor policy of make demo's video episode (overshoot, episode 0): retreat, retry
# at the glass perceived again, finish the pour.
DEMO_VIDEO_POLICY = "recover"
# make demo's table: each episode under these policies, beside its open-loop twin.
DEMO_POLICIES = ("retreat", "recover")
DEMO_SCENARIOS = ("pouring/nominal.yaml", "pouring/overshoot.yaml")


def _print_summary(summary: ScenarioSummary, log_dir: Path | None) -> None:
    print(prevention_table([summary]))
    harm = "; ".join(f"{name} {h.text()}" for name, h in summary.harm.items())
    print(
        f"task success {rate_text(summary.task_success)}"
        + (f", open loop / closed loop: {harm}" if harm else "")
        + f", {summary.sim_seconds:.1f} sim s in {summary.wall_seconds:.1f} wall s"
    )
    if summary.retries.total:  # the recover policy retried
        cost = summary.recovery_time_s
        print(
            f"recover: {summary.retries.total} retries; outcomes "
            + ", ".join(f"{k} {v}" for k, v in summary.outcomes.items())
            + ("" if cost is None else f"; recovery cost {cost['median']:.1f} s median")
        )
    if log_dir is not None:
        print(f"episode logs: {log_dir}/")


def _run(args: argparse.Namespace) -> int:
    inputs = load_inputs(
        args.scenario, args.seed, args.gui, split=args.split, overrides=models_override(args)
    )
    scenario, task = inputs.scenario, inputs.task
    episodes = args.episodes or scenario.episodes
    out = Path(args.out) / scenario.name
    options = RunOptions(
        log_dir=out,
        log_frames=args.log_frames,
        presentation_fps=FPS if args.video else None,
    )
    t0 = time.perf_counter()
    runs = list(run_scenario(inputs, episodes, args.policy, options, 0 if args.video else None))
    pairs = [pair for pair, _ in runs]
    summary = summarize(scenario.name, pairs, time.perf_counter() - t0)
    if args.video:
        first, frames = runs[0]
        log = dict(np.load(first.closed.log)) if first.closed.log else {}
        harm = [(f.name, f.unit) for f in first.closed.harm_figures]
        write_video(Path(args.video), frames, log, [s.id for s in task.skills], harm)
    verdicts = judge(scenario.expect, summary)
    if args.json:
        print(json.dumps(summary.to_json() | {"expect": [v.to_json() for v in verdicts]}))
    else:
        _print_summary(summary, out)
        if args.video:
            print(f"video: {args.video}")
    print_goals(verdicts, args.json)
    return 0


def _demo(args: argparse.Namespace) -> int:
    """Pouring nominal + overshoot under retreat and recover against open-loop twins; tables,
    plots and the video of one recovered overshoot."""
    out = Path(args.out)
    paths = [str(SCENARIOS_DIR / name) for name in DEMO_SCENARIOS]
    results = out / "demo.jsonl"
    results.unlink(missing_ok=True)
    jobs = plan_jobs(paths, args.episodes, DEMO_POLICIES, RunOptions(log_dir=out / "logs"))
    print(
        f"Pouring, closed loop ({' and '.join(DEMO_POLICIES)}) against open-loop twins: "
        f"{len(jobs)} runs on {args.workers} workers",
        file=sys.stderr,
    )
    records = list(run_jobs(jobs, results, args.workers, progress=True))
    table = suite_table(records)
    print(prevention_table(table))
    print(f"\nTask outcomes\n{outcome_table(table)}")
    inputs = load_inputs(paths[1])
    task = inputs.task
    # its own directory: the suite's episode 0 logs stay as written
    video_options = RunOptions(log_dir=out / "video", keep_frames=True, presentation_fps=FPS)
    pair, frames = run_pair(inputs, 0, DEMO_VIDEO_POLICY, video_options)
    name = f"overshoot_{DEMO_VIDEO_POLICY}"
    figure = plot_episode(Path(pair.closed.log), out / f"{name}.png")
    plot_episode(Path(pair.open.log), out / "overshoot_open_loop.png")
    log = dict(np.load(pair.closed.log))
    video = write_video(
        out / f"{name}.mp4",
        frames,
        log,
        [s.id for s in task.skills],
        [(f.name, f.unit) for f in pair.closed.harm_figures],
    )
    print(f"results: {results}\nplot: {figure}\nvideo: {video}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser("run", help="run a scenario closed loop against its open-loop twin")
    run.add_argument("scenario", help="scenario YAML file (a path, or e.g. pouring/nominal.yaml)")
    run.add_argument("--episodes", type=int, help="episodes (default: the scenario's)")
    run.add_argument("--seed", type=int, help="override the scenario's seed")
    add_split(run)
    add_policy(run)
    add_models(run)
    run.add_argument("--gui", action="store_true", help="show the PyBullet GUI")
    run.add_argument("--video", metavar="PATH", help="MP4 of episode 0's closed loop")
    run.add_argument("--out", default="out", help="directory for episode logs (default out)")
    add_json(run, "one JSON summary")
    run.add_argument(
        "--log-frames",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="keep the monitor's frames and settings in each log, for moe-demo replay (default on)",
    )
    run.set_defaults(func=_run)

    demo = sub.add_parser("demo", help="the end-to-end demonstration (make demo)")
    demo.add_argument("--episodes", type=int, default=4, help="episodes per scenario")
    add_workers(demo)
    demo.add_argument("--out", default="out", help="output directory")
    demo.set_defaults(func=_demo)
