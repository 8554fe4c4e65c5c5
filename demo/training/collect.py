"""The simulated executions training learns from, run in worker processes.

* Demonstrations: the scripted reference motion performed with human-like variability in the
  nominal world (:func:`collect_demonstrations`).
* Autonomous runs: the learned DMPs executed nominally, their monitor features kept
  (:func:`collect_autonomous`).
* VLM data: the DMPs executed across the task's scenarios, camera frames labelled from the
  simulator's state and the GMR's verdicts kept for its calibration
  (:func:`collect_vlm_episodes`).

Each job is a module-level function of one tuple, so that a spawned worker can unpickle it;
its seed comes from :mod:`demo.training.plan`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from demo.config.scenario import Scenario
from demo.config.task import ExtraViews, TaskDefinition
from demo.parallel import parallel_map
from demo.run.models import TaskModels
from demo.run.rollout import Harness, Rollout, build_rollout, build_world
from demo.training.calibrate import gmr_margin
from demo.training.dataset import label_index
from demo.training.plan import (
    AUTONOMOUS_STAGE,
    DEMONSTRATION_STAGE,
    autonomous_scenarios,
    vlm_data_seeds,
    wordings,
)
from detectors import GMRExpert
from robots.camera import Camera
from skills.demonstration import perform_reference
from skills.dmp import CartesianDMP
from skills.executor import Tick

VIEW_STREAM = 7  # appended to an episode's seed: the random stream of its extra views
MAX_ATTEMPTS_PER_RUN = 3  # a stage gives up after this many attempts per run asked for


def collect_demonstrations(
    task: TaskDefinition, scenario: Scenario, workers: int, progress: bool
) -> list[dict]:
    """``training.kinesthetic_demos`` successful demonstrations in ``scenario``'s world
    without its anomaly, each ``{"records": [per-skill record], "attempt": seed index}``."""
    plan = task.training
    return _successful(
        _demonstrate,
        [(scenario, task)],
        plan.kinesthetic_demos,
        plan.seed,
        DEMONSTRATION_STAGE,
        workers,
        "demonstrations",
        progress,
    )


def collect_autonomous(
    task: TaskDefinition,
    scenario: Scenario,
    dmps: dict[str, CartesianDMP],
    workers: int,
    progress: bool,
) -> list[dict]:
    """``training.autonomous_runs`` successful nominal executions of ``dmps``, one in each of
    :func:`~demo.training.plan.autonomous_scenarios`, each ``{"features": {skill: {group:
    array}}, "attempt": seed index}``."""
    plan = task.training
    runs = autonomous_scenarios(task, scenario, plan.autonomous_runs)
    return _successful(
        _autonomous,
        [(run, task, dmps) for run in runs],
        plan.autonomous_runs,
        plan.seed,
        AUTONOMOUS_STAGE,
        workers,
        "autonomous runs",
        progress,
    )


def collect_vlm_episodes(
    task: TaskDefinition,
    dmps: dict[str, CartesianDMP],
    gmr: GMRExpert | None,
    workers: int,
    progress: bool,
) -> list[dict]:
    """Every VLM-data episode (:mod:`demo.training.dataset`), in dataset order."""
    return _map(_vlm_episode, vlm_data_jobs(task, dmps, gmr), workers, "VLM dataset", progress)


def vlm_data_jobs(task: TaskDefinition, dmps: dict, gmr: GMRExpert | None) -> list[tuple]:
    """One :func:`_vlm_episode` job per VLM-data episode, in dataset order, each on its own
    training-stream seed (:func:`~demo.training.plan.vlm_data_seeds`)."""
    camera_hz = task.training.vlm.camera_hz
    return [(scenario, task, dmps, seed, camera_hz, gmr) for scenario, seed in vlm_data_seeds(task)]


def moved_camera(camera: Camera, views: ExtraViews, rng: np.random.Generator) -> Camera:
    """``camera`` with its eye, aim and light moved uniformly within ``views``' jitters. It
    draws the whole scene each frame: a kept background pays only over many frames."""
    shifts = [rng.uniform(-j, j, 3) for j in (views.eye_jitter, views.target_jitter)]
    light = rng.uniform(-views.light_jitter, views.light_jitter, 3)
    return camera.moved(*shifts, light).whole_scene()


def _demonstrate(args: tuple) -> dict:
    scenario, task, seed = args
    rng = np.random.default_rng(seed)
    world = build_world(replace(scenario, anomaly=None), task, rng)
    try:
        records = perform_reference(
            world.robot,
            task.skills,
            rng,
            task.training.variability,
            control_steps_per_tick=scenario.rates.control_steps_per_monitor,
            on_tick=[lambda skill, progress, _features: world.on_tick(skill, progress)],
        )
        ok = world.success()
    finally:
        world.close()
    return {"records": records, "success": ok}


def _data_rollout(
    scenario: Scenario,
    task: TaskDefinition,
    dmps: dict[str, CartesianDMP],
    seed: tuple,
    camera_period: float | None,
    collect: Callable[[Tick], None],
    time_limit: float | None = None,
) -> Rollout:
    """An open-loop, unmonitored execution of the learned DMPs on the training stream, with a
    data collector on every tick (and camera frames every ``camera_period`` s, if given),
    ended at ``time_limit`` s if given."""
    harness = Harness(
        rng=np.random.default_rng(seed),
        monitor=False,
        record=False,
        camera_period=camera_period,
        hooks_post=(collect,),
        time_limit=time_limit,
    )
    models = TaskModels(task.name, dmps)
    return build_rollout(scenario, task, models, policy="none", harness=harness)


def run_collecting(
    scenario: Scenario,
    task: TaskDefinition,
    dmps: dict[str, CartesianDMP],
    seed: tuple,
    collect: Callable[[Tick], None],
    time_limit: float | None = None,
) -> None:
    """Run one open-loop, unmonitored episode of ``dmps`` on the training-stream ``seed``
    without a camera, ``collect`` called on every tick."""
    with _data_rollout(scenario, task, dmps, seed, None, collect, time_limit) as rollout:
        rollout.run()


def _autonomous(args: tuple) -> dict:
    scenario, task, dmps, seed = args
    features: dict[str, dict[str, list]] = {}

    def keep(tick: Tick) -> None:
        if tick.phase == "skill":
            per = features.setdefault(tick.skill, {})
            for name, value in tick.observation.features.items():
                per.setdefault(name, []).append(value)

    with _data_rollout(replace(scenario, anomaly=None), task, dmps, seed, None, keep) as rollout:
        outcome = rollout.run()
        ok = rollout.world.success() and outcome.status == "success"
    return {
        "features": {s: {k: np.asarray(v) for k, v in f.items()} for s, f in features.items()},
        "success": ok,
    }


def _vlm_episode(args: tuple) -> dict:
    scenario, task, dmps, seed, camera_hz, gmr = args
    frames, labels, texts, frame_skill, frame_progress = [], [], [], [], []
    gmr_rows: list[tuple[float, bool, bool]] = []  # (margin, verdict, ground truth) per tick
    descriptions = wordings(task, seed)
    views = task.training.vlm.views
    # The extra views draw from a stream of their own: the simulation's draws, and so the
    # monitor camera's frames, stay what they are without views.
    view_rng = np.random.default_rng((*seed, VIEW_STREAM))
    world = None
    current = [None]  # the skill the GMR was last reset for

    def add(frame: np.ndarray, label: str | None, tick: Tick) -> None:
        frames.append(frame)
        labels.append(label_index(label))
        texts.append(descriptions[tick.skill])
        frame_skill.append(tick.skill)
        frame_progress.append(tick.progress)

    def keep(tick: Tick) -> None:
        if tick.observation.frame is not None:
            add(tick.observation.frame, world.vlm_label(tick.skill, tick.progress), tick)
            for _ in range(views.count):
                camera = moved_camera(world.robot.camera, views, view_rng)
                add(camera.render(), world.vlm_label(tick.skill, tick.progress, camera), tick)
        if gmr is not None and tick.phase == "skill" and tick.skill in gmr.skills:
            if current[0] != tick.skill:
                gmr.reset(tick.skill)
                current[0] = tick.skill
            out = gmr.step(tick.observation)
            if out.confidence > 0.0:  # not an abstention
                modalities = gmr.models[tick.skill].modalities
                gmr_rows.append((gmr_margin(out, modalities), out.anomaly, world.ground_truth()))

    with _data_rollout(scenario, task, dmps, seed, 1.0 / camera_hz, keep) as rollout:
        world = rollout.world
        rollout.run()
    return {
        "frames": np.asarray(frames, np.uint8),
        "labels": np.asarray(labels),
        "texts": texts,
        "skills": frame_skill,
        "progress": np.asarray(frame_progress, float),
        "gmr": np.asarray(gmr_rows, float).reshape(-1, 3),
    }


def _map(fn: Callable, jobs: Sequence, workers: int, desc: str, progress: bool) -> list:
    return list(parallel_map(fn, jobs, workers, desc, progress))


def _successful(
    fn: Callable,
    prefixes: list,
    count: int,
    seed: int,
    stage: int,
    workers: int,
    desc: str,
    progress: bool,
) -> list[dict]:
    """``count`` successful runs of ``fn`` (the GMR learns what success looks like): run
    ``j`` takes the job arguments ``prefixes[j % len(prefixes)]``, seeds are
    ``(seed, stage, i)`` for i = 0, 1, ..., and a failed run is tried again with the next
    unused seed and its own arguments, until all succeeded (at most 3x ``count`` attempts).
    In the order of their seeds."""
    seeds = {run: run for run in range(count)}
    done: dict[int, dict] = {}
    attempt = count  # the next unused seed
    tries = 0
    pending = list(range(count))
    while pending and tries < MAX_ATTEMPTS_PER_RUN * count:
        jobs = [(*prefixes[run % len(prefixes)], (seed, stage, seeds[run])) for run in pending]
        failed = []
        for run, result in zip(pending, _map(fn, jobs, workers, desc, progress), strict=True):
            tries += 1
            if result["success"]:
                done[run] = {**result, "attempt": seeds[run]}
            else:
                seeds[run], attempt = attempt, attempt + 1
                failed.append(run)
        pending = failed
    if pending:
        raise RuntimeError(
            f"{desc}: only {len(done)} of {count} runs succeeded in "
            f"{tries} attempts; check the task's keyframes"
        )
    return sorted(done.values(), key=lambda run: run["attempt"])
