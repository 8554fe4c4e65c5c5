"""The ``moe-demo`` command line.

Exit status: 0 on success (``replay``: 1 when a replayed decision differs), 2 on bad input (a
malformed scenario, a missing file or model), with one line on stderr naming the file, the key
and what was expected (or the command to run).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from demo.config import ConfigError
from demo.errors import UserError

EXIT_BAD_INPUT = 2
# The supervisor policy of make demo's video episode (overshoot, episode 0): retreat, retry
# at the glass perceived again, finish the pour.
DEMO_VIDEO_POLICY = "recover"
# make demo's table: each episode under these policies, beside its open-loop twin.
DEMO_POLICIES = ("retreat", "recover")


def _cmd_check(args: argparse.Namespace) -> int:
    from demo.config import load_yaml
    from demo.scenario import load_scenario_and_task
    from demo.task import load_task

    for path in args.scenarios:
        if "skills" in load_yaml(path):  # a task file (scenarios/tasks/*.yaml)
            task = load_task(path)
            print(f"{path}: ok (task {task.name}, skills {', '.join(s.id for s in task.skills)})")
            continue
        scenario, _ = load_scenario_and_task(path)  # the task, if named, is validated too
        print(f"{path}: ok ({scenario.name}, {scenario.episodes} episodes, seed {scenario.seed})")
    return 0


def _print_summary(summary: dict, log_dir: Path | None) -> None:
    from demo.report import harm_text, prevention_table, rate_text

    print(prevention_table([summary]))
    harm = "; ".join(f"{name} {harm_text(h)}" for name, h in summary["harm"].items())
    print(
        f"task success {rate_text(summary['task_success_ci'])}"
        + (f", open loop / closed loop: {harm}" if harm else "")
        + f", {summary['sim_seconds']:.1f} sim s in {summary['wall_seconds']:.1f} wall s"
    )
    if summary.get("retries", {}).get("total"):  # the recover policy retried
        outcomes = summary["outcomes"]
        cost = summary["recovery_time_s"]
        print(
            f"recover: {summary['retries']['total']} retries; outcomes "
            + ", ".join(f"{k} {v}" for k, v in outcomes.items())
            + ("" if cost is None else f"; recovery cost {cost['median']:.1f} s median")
        )
    if log_dir is not None:
        print(f"episode logs: {log_dir}/")


def _cmd_run(args: argparse.Namespace) -> int:
    from demo.expectations import judge
    from demo.presentation import FPS
    from demo.rollout import load_inputs
    from demo.runner import run_scenario

    inputs = load_inputs(args.scenario, args.seed, args.gui, split=args.split)
    scenario, task = inputs.scenario, inputs.task
    episodes = args.episodes or scenario.episodes
    out = Path(args.out) / scenario.name
    summary, pairs, frames = run_scenario(
        inputs,
        episodes,
        args.policy,
        out,
        video_episode=0 if args.video else None,
        log_frames=args.log_frames,
        presentation_fps=FPS if args.video else None,
    )
    if args.video:
        import numpy as np

        from demo.video import write_video

        log = dict(np.load(pairs[0].closed.log)) if pairs[0].closed.log else {}
        harm = [(f.name, f.unit) for f in pairs[0].closed.harm_figures]
        write_video(Path(args.video), frames, log, [s.id for s in task.skills], harm)
    verdicts = judge(scenario.expect, summary)
    summary["expect"] = [v.to_json() for v in verdicts]
    if args.json:
        print(json.dumps(summary))
    else:
        _print_summary(summary, out)
        if args.video:
            print(f"video: {args.video}")
    _print_goals(verdicts, args.json)
    return 0


def _cmd_suite(args: argparse.Namespace) -> int:
    from demo.records import read_records
    from demo.report import outcome_table, prevention_table
    from demo.suite import plan_jobs, suite_table

    paths = args.paths or sorted(
        str(p) for p in Path("scenarios").glob("*/*.yaml") if p.parent.name != "tasks"
    )
    results = _results_file(args)
    log_dir = str(Path(args.out) / "logs")
    jobs = plan_jobs(
        paths,
        args.episodes,
        args.policy,
        log_dir,
        args.split,
        args.log_frames,
        args.oracle_latency,
        first_episode=args.first_episode,
        ponr=args.ponr,
    )
    _run_unfinished(jobs, results, args)
    planned = {(j.scenario_path, j.split) for j in jobs}
    records = [r for r in read_records(results) if (r.scenario_path, r.split) in planned]
    table = suite_table(records)
    verdicts = _judge_goals(sorted({path for path, _ in planned}), table)
    if args.json:
        print(json.dumps(table))
    else:
        splits = ", ".join(sorted({split for _, split in planned}))
        print(prevention_table(table))
        print(f"\nTask outcomes\n{outcome_table(table)}")
        print(f"results: {results} ({splits} split)")
    _print_goals(verdicts, args.json)
    return 0


def _judge_goals(paths: Sequence[str], summaries: Sequence[dict]) -> list:
    """Every stated goal of the scenario files against their rows of the table (each row
    gains its verdicts under ``expect``). The goals were set for the scenario's own policy:
    rows of other policies (``--policy``) are not judged."""
    from demo.expectations import judge
    from demo.scenario import load_scenario

    by_name = {(row["scenario"], row.get("policy")): row for row in summaries}
    verdicts = []
    for path in paths:
        scenario = load_scenario(path)
        row = by_name.get((scenario.name, scenario.supervisor.type))
        if row is not None:
            judged = judge(scenario.expect, row)
            row["expect"] = [v.to_json() for v in judged]
            verdicts += judged
    return verdicts


def _print_goals(verdicts: Sequence, as_json: bool) -> None:
    """The goals not met, after the table (on stderr when stdout carries JSON)."""
    from demo.expectations import unmet_text

    report = unmet_text(verdicts)
    if report:
        print(report, file=sys.stderr if as_json else sys.stdout)


def _results_file(args: argparse.Namespace) -> Path:
    """The suite's (or sweep's) results file; an existing one only with ``--resume``."""
    results = Path(args.results)
    if results.exists() and not args.resume:
        raise UserError(f"{results} exists: pass --resume to continue it, or --results NEW.jsonl")
    return results


def _run_unfinished(jobs: Sequence, results: Path, args: argparse.Namespace) -> None:
    """Run the jobs not yet in ``results`` (with ``--resume``), appending each as it ends."""
    from demo.suite import done_keys, run_jobs

    done = done_keys(results) if args.resume else set()
    todo = [j for j in jobs if j.key not in done]
    print(
        f"{len(todo)} of {len(jobs)} episodes to run ({len(jobs) - len(todo)} already in "
        f"{results}), {args.workers} workers",
        file=sys.stderr,
    )
    for _ in run_jobs(todo, results, args.workers, progress=not args.quiet, backend=args.backend):
        pass


def _cmd_train(args: argparse.Namespace) -> int:
    from demo.training import train_task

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


def _cmd_eval(args: argparse.Namespace) -> int:
    from demo.evaluation import evaluate, format_table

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
        overrides=_single_overrides(args.set),
    )
    print(json.dumps(result) if args.json else format_table(result))
    return 0


def _single_overrides(sets: list[str] | None) -> tuple[tuple[str, object], ...]:
    """``--set KEY=VALUE`` options with one value each: the sweep's grid of one point."""
    from demo.sweep import grid

    points = grid(sets or [])
    if len(points) != 1:
        raise UserError(
            f"--set {' '.join(sets or [])!r}: one value per key here, not a grid of "
            f"{len(points)} points (a grid: moe-demo sweep)"
        )
    return points[0]


def _cmd_facts(args: argparse.Namespace) -> int:
    from collections import defaultdict

    from demo.facts import format_facts
    from demo.records import read_records

    results = Path(args.results)
    if not results.exists():
        raise UserError(f"{results}: no such results file (moe-demo suite --results writes one)")
    by_scenario = defaultdict(list)
    for record in read_records(results):
        if not record.crashed and (not args.scenario or record.scenario in args.scenario):
            by_scenario[record.scenario].append(record.pair)
    print(format_facts(by_scenario))
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from demo.replay import replay

    reports = [replay(path, args.models) for path in args.episodes]
    for report in reports:
        print(json.dumps(report.to_json()) if args.json else report.text())
    return 1 if any(r.total for r in reports) else 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from demo.records import read_records
    from demo.suite import suite_table
    from demo.sweep import format_sweep, grid, plan_sweep, plot_sweep

    if not args.set:
        raise UserError("sweep: name at least one --set KEY=V1,V2,...")
    results = _results_file(args)
    points = grid(args.set)
    log_dir = str(Path(args.out) / "logs")
    jobs = plan_sweep(
        args.scenarios,
        points,
        args.episodes,
        args.policy,
        log_dir,
        args.split,
        first_episode=args.first_episode,
    )
    print(f"{len(points)} grid points", file=sys.stderr)
    _run_unfinished(jobs, results, args)
    keys = {j.key for j in jobs}
    rows = suite_table([r for r in read_records(results) if r.key in keys])
    png = plot_sweep(rows, results.with_suffix(".png"))
    if args.json:
        print(json.dumps(rows))
    else:
        print(format_sweep(rows))
        print(f"results: {results}\npicture: {png}")
    return 0


def _cmd_bounds(args: argparse.Namespace) -> int:
    from demo.bounds import bounds_table, moe_points, oracle_curves, plot_bounds
    from demo.records import read_records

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


def _cmd_calibration(args: argparse.Namespace) -> int:
    from demo.calibration_report import calibration_table, load_calibration, plot_calibration
    from demo.models import models_dir
    from demo.scenario import nominal_scenario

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


def _cmd_ood(args: argparse.Namespace) -> int:
    from demo.ood_report import ood_summary, ood_table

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


def _cmd_ponr(args: argparse.Namespace) -> int:
    from demo.ponr import ponr_summary, scenario_ponr
    from demo.ponr_report import episode_table, plot_ponr, read_rows, summary_table
    from demo.scenario import load_scenario

    scenarios = [load_scenario(p) for p in args.scenarios]  # every file valid before any run
    done = read_rows(args.results) if args.results else []
    out = open(args.results, "a") if args.results else None  # noqa: SIM115 (kept open)
    results = []
    try:
        for path, scenario in zip(args.scenarios, scenarios, strict=True):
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
                if out is not None:  # a line per finished episode: an interruption keeps them
                    out.write(json.dumps(row) + "\n")
                    out.flush()
            rows.sort(key=lambda r: r["episode"])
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


def _cmd_schema(args: argparse.Namespace) -> int:
    from demo.schema import schema_markdown

    print(schema_markdown(), end="")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from demo.plots import plot_episode

    path = Path(args.episode)
    if not path.is_file():
        raise UserError(f"{path}: no such episode log (moe-demo run writes them under out/)")
    print(plot_episode(path, Path(args.out) if args.out else None))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from demo.bench import BENCHMARKS, print_bench, run_bench

    if args.what not in BENCHMARKS:
        raise UserError(f"unknown benchmark {args.what!r}; valid: {', '.join(BENCHMARKS)}")
    print_bench(run_bench(args.what, args.scenario, args.suite_episodes), args.json)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """Pouring nominal + overshoot under retreat and recover against open-loop twins; tables,
    plots and the video of one recovered overshoot."""
    import numpy as np

    from demo.plots import plot_episode
    from demo.presentation import FPS
    from demo.report import outcome_table, prevention_table
    from demo.rollout import load_inputs
    from demo.runner import run_pair
    from demo.suite import plan_jobs, run_jobs, suite_table
    from demo.video import write_video

    out = Path(args.out)
    paths = ["scenarios/pouring/nominal.yaml", "scenarios/pouring/overshoot.yaml"]
    results = out / "demo.jsonl"
    results.unlink(missing_ok=True)
    jobs = plan_jobs(paths, args.episodes, DEMO_POLICIES, str(out / "logs"))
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
    pair, frames = run_pair(  # its own directory: the suite's episode 0 logs stay as written
        inputs, 0, DEMO_VIDEO_POLICY, out / "video", keep_frames=True, presentation_fps=FPS
    )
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


def _cmd_controller(args: argparse.Namespace) -> int:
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


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= 0")
    return value


def _policy_list(text: str) -> tuple[str, ...]:
    """``--policy retreat,recover``: supervisor policies, each one of skills.supervisor's."""
    from skills.supervisor import POLICIES

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in POLICIES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown policy {', '.join(unknown) or repr(text)}; valid: {', '.join(POLICIES)}"
        )
    return names


def _add_first_episode(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--first-episode",
        type=_non_negative_int,
        default=0,
        metavar="K",
        help="start at episode K of the seed stream (default 0): a range not run before gives "
        "figures on seeds nobody looked at",
    )


def _add_split(parser: argparse.ArgumentParser) -> None:
    from demo.seeds import SPLITS

    parser.add_argument(
        "--split",
        choices=SPLITS,
        help="seed stream: dev (tuning may look at it) or test (reported figures); "
        "default: the scenario file's (dev)",
    )


def build_parser() -> argparse.ArgumentParser:
    from skills.supervisor import POLICIES

    parser = argparse.ArgumentParser(
        prog="moe-demo",
        description="Closed-loop multimodal anomaly detection on a simulated Franka Panda.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    check = sub.add_parser("check", help="validate scenario and task files")
    check.add_argument("scenarios", nargs="+", help="scenario or task YAML files")
    check.set_defaults(func=_cmd_check)

    run = sub.add_parser("run", help="run a scenario closed loop against its open-loop twin")
    run.add_argument("scenario", help="scenario YAML file")
    run.add_argument("--episodes", type=int, help="episodes (default: the scenario's)")
    run.add_argument("--seed", type=int, help="override the scenario's seed")
    _add_split(run)
    run.add_argument("--policy", choices=tuple(POLICIES), help="override the supervisor policy")
    run.add_argument("--gui", action="store_true", help="show the PyBullet GUI")
    run.add_argument("--video", metavar="PATH", help="MP4 of episode 0's closed loop")
    run.add_argument("--out", default="out", help="directory for episode logs (default out)")
    run.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    run.add_argument(
        "--log-frames",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="keep the monitor's frames and settings in each log, for moe-demo replay (default on)",
    )
    run.set_defaults(func=_cmd_run)

    suite = sub.add_parser("suite", help="many scenarios in parallel, results as JSON lines")
    suite.add_argument("paths", nargs="*", help="scenario files (default: all)")
    suite.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    suite.add_argument("--episodes", type=int, help="episodes per scenario")
    _add_first_episode(suite)
    suite.add_argument(
        "--policy",
        type=_policy_list,
        help="override the supervisor policy; several, comma-separated (e.g. retreat,recover), "
        "run each episode under each beside the same open-loop twin",
    )
    suite.add_argument("--results", default="out/suite.jsonl", help="JSON-lines results file")
    suite.add_argument("--resume", action="store_true", help="skip episodes already done")
    _add_split(suite)
    suite.add_argument("--backend", choices=("local", "ray"), default="local")
    suite.add_argument("--out", default="out", help="directory for episode logs")
    suite.add_argument("--json", action="store_true", help="print the table as JSON")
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
    suite.add_argument("--quiet", action="store_true", help="no progress bar")
    suite.set_defaults(func=_cmd_suite)

    train = sub.add_parser("train", help="train a task's DMPs, GMR and VLM from simulation")
    train.add_argument("task", help="task name (scenarios/tasks/TASK.yaml)")
    train.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    train.add_argument("--out", help="model directory (default models/TASK)")
    train.add_argument("--no-vlm", action="store_true", help="only DMPs and GMR")
    train.add_argument(
        "--dataset",
        help="the VLM data file: read if it exists, else simulated and written there (.npz)",
    )
    train.add_argument("--quiet", action="store_true", help="no progress bars")
    train.set_defaults(func=_cmd_train)

    ev = sub.add_parser("eval", help="the paper's Table I on a held-out evaluation set")
    ev.add_argument("task", help="task name")
    ev.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    _add_split(ev)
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
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.set_defaults(func=_cmd_eval)

    facts = sub.add_parser("facts", help="per-scenario details behind a suite's table")
    facts.add_argument("results", help="a suite's JSON-lines results file")
    facts.add_argument("--scenario", nargs="*", help="only these scenario names")
    facts.set_defaults(func=_cmd_facts)

    replay = sub.add_parser(
        "replay",
        help="run the monitor offline over recorded episodes; exit 1 if a decision differs",
    )
    replay.add_argument("episodes", nargs="+", help="episode logs (.npz) recorded with frames")
    replay.add_argument("--models", help="model directory (default: the one the run used)")
    replay.add_argument("--json", action="store_true", help="one JSON object per log")
    replay.set_defaults(func=_cmd_replay)

    sweep = sub.add_parser("sweep", help="a grid over scenario fields, run as a suite")
    sweep.add_argument("scenarios", nargs="+", help="scenario files")
    sweep.add_argument(
        "--set",
        action="append",
        metavar="KEY=V1,V2",
        help="a field by its dotted path and the values to try (repeat for a grid)",
    )
    sweep.add_argument("--episodes", type=int, help="episodes per scenario and grid point")
    _add_first_episode(sweep)
    sweep.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    sweep.add_argument("--policy", choices=tuple(POLICIES), help="override the supervisor policy")
    sweep.add_argument("--results", default="out/sweep.jsonl", help="JSON-lines results file")
    sweep.add_argument("--resume", action="store_true", help="skip episodes already done")
    sweep.add_argument("--backend", choices=("local", "ray"), default="local")
    sweep.add_argument("--out", default="out", help="directory for episode logs")
    _add_split(sweep)
    sweep.add_argument("--json", action="store_true", help="print the table as JSON")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=_cmd_sweep)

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
    bounds.add_argument("--json", action="store_true", help="print the figures as JSON")
    bounds.set_defaults(func=_cmd_bounds)

    calibration = sub.add_parser(
        "calibration", help="the experts' reliability diagrams and ECEs, before and after"
    )
    calibration.add_argument("task", help="task name (scenarios/tasks/TASK.yaml)")
    calibration.add_argument("--models", help="model directory (default models/TASK)")
    calibration.add_argument("--out", help="the picture (default out/calibration_TASK.png)")
    calibration.add_argument("--json", action="store_true", help="print the record as JSON")
    calibration.set_defaults(func=_cmd_calibration)

    ood = sub.add_parser(
        "ood", help="per scenario, how unfamiliar the VLM found the frames, and who decided"
    )
    ood.add_argument("logs", nargs="+", help="episode logs (.npz) or directories of them")
    ood.add_argument("--json", action="store_true", help="print the rows as JSON")
    ood.set_defaults(func=_cmd_ood)

    ponr = sub.add_parser(
        "ponr", help="the point of no return of each episode, and the MoE's margin against it"
    )
    ponr.add_argument("scenarios", nargs="+", help="scenario YAML files (anomaly scenarios)")
    ponr.add_argument("--episodes", type=int, help="episodes (default: the scenario's)")
    _add_first_episode(ponr)
    ponr.add_argument(
        "--results",
        metavar="FILE",
        help="append one JSON line per finished episode; episodes already there are not rerun",
    )
    ponr.add_argument(
        "--plot", metavar="PNG", help="also draw each scenario's read-off oracle curve and the MoE"
    )
    ponr.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    _add_split(ponr)
    ponr.add_argument("--json", action="store_true", help="print one JSON object")
    ponr.add_argument("--quiet", action="store_true", help="no progress bar")
    ponr.set_defaults(func=_cmd_ponr)

    schema = sub.add_parser("schema", help="print the scenario/task file reference (Markdown)")
    schema.set_defaults(func=_cmd_schema)

    plot = sub.add_parser("plot", help="Fig. 3-style picture of an episode log")
    plot.add_argument("episode", help="episode log (.npz)")
    plot.add_argument("--out", help="PNG path (default: beside the log)")
    plot.set_defaults(func=_cmd_plot)

    bench = sub.add_parser("bench", help="performance figures, measured side by side")
    bench.add_argument(
        "what",
        nargs="?",
        default="all",
        help="all (default), control, closed_loop, frame, busy or profile",
    )
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument(
        "--scenario",
        default="scenarios/pouring/nominal.yaml",
        help="scenario for the closed-loop and suite figures",
    )
    bench.add_argument(
        "--suite-episodes", type=int, default=4, help="episodes per suite-throughput measurement"
    )
    bench.set_defaults(func=_cmd_bench)

    demo = sub.add_parser("demo", help="the end-to-end demonstration (make demo)")
    demo.add_argument("--episodes", type=int, default=4, help="episodes per scenario")
    demo.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    demo.add_argument("--out", default="out", help="output directory")
    demo.set_defaults(func=_cmd_demo)

    controller = sub.add_parser("controller", help="figures of the impedance controller")
    controller.set_defaults(func=_cmd_controller)
    return parser


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    from detectors.io import FormatVersionError

    # A SIGTERM (kill, a job scheduler) ends a run as Ctrl-C does: the worker pool is
    # terminated with it instead of running on as orphans, and finished episodes stay written.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, UserError, FormatVersionError) as err:
        print(f"moe-demo: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("moe-demo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
