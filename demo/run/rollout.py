"""Rollouts: the one place where a world, an executor, a monitor, a supervisor and a recorder
are put together from (scenario, task, models, episode, policy).

Every command builds its episodes here (``run``, ``suite``, ``train``'s data collection,
``eval`` and ``bench``), so they all run the same loop with the same rates:

* the executor ticks the monitor every ``rates.control_steps_per_monitor`` control steps;
* the camera renders on the first tick at least ``camera.period`` s after its last frame, and
  only when someone looks (a VLM expert, kept frames, or an explicit ``camera_period``):
  a frame costs about 5 ms here (``moe-demo bench frame``).

The episode's generator comes from the scenario's seed, its split and the episode index
(:mod:`demo.config.seeds`; dev: ``numpy.random.default_rng([scenario.seed, episode])``): the same
scenario, seed, split and episode give the same world, the same anomaly and the same log,
which is what makes the open-loop twin (same episode, policy ``none``) a fair comparison.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from demo.config.loader import ConfigError
from demo.config.scenario import MonitorSettings, Overrides, Scenario, load_scenario_and_task
from demo.config.seeds import Split, episode_generator, fault_generator, sensing_generator
from demo.config.task import TaskDefinition
from demo.errors import UserError
from demo.run.models import TaskModels, load_models, models_dir
from demo.run.options import RunOptions
from demo.run.oracle import make_oracle
from demo.run.presentation import PresentationCamera
from demo.run.recorder import EpisodeRecorder
from detectors import GMRExpert, Monitor, VLMExpert
from detectors.sensor_health import HealthLimits
from robots.faults import CameraLatency, FaultySensors, draw_faults, faults_of
from robots.registry import world_type
from robots.task_world import TaskWorld
from skills.executor import ExecutorSettings, Outcome, PostTickHook, TaskExecutor
from skills.library import expected_state_tables
from skills.robot import Robot
from skills.supervisor import SupervisorConfig, make_policy

AUTO = "auto"  # camera_period: render only when a VLM expert or a frame recorder looks


@dataclass(frozen=True)
class RunInputs:
    """What a run needs: a scenario, its task and the task's trained models."""

    scenario: Scenario
    task: TaskDefinition
    models: TaskModels


def load_inputs(
    path: str | Path,
    seed: int | None = None,
    gui: bool = False,
    need_models: bool = True,
    split: Split | None = None,
    overrides: Overrides = (),
) -> RunInputs:
    """A scenario file with its task and the models its monitor needs; ``seed`` and ``split``
    (dev or test, see demo.config.seeds) override the file's, as ``overrides`` do any field by its
    dotted path (:func:`demo.config.scenario.apply_overrides`).

    Raises:
        ConfigError: The file, or the task it names, does not fit the schema.
        MissingModelsError: Trained models are missing (the message names the command).
    """
    scenario, task = load_scenario_and_task(path, overrides)
    if task is None:
        raise ConfigError(str(path), "task", "missing: name the task (e.g. pouring) to run it")
    if seed is not None:
        scenario = replace(scenario, seed=seed)
    if split is not None:
        scenario = replace(scenario, split=split)
    if gui:
        scenario = replace(scenario, world=replace(scenario.world, gui=True))
    models = TaskModels(task.name, {})
    if need_models:
        models = load_models(
            task.name,
            models_dir(task.name, scenario.models),
            need_gmr="gmr" in scenario.monitor.experts,
            need_vlm="vlm" in scenario.monitor.experts,
        )
    return RunInputs(scenario, task, models)


def episode_rng(scenario: Scenario, episode: int) -> np.random.Generator:
    """The one generator of an episode: the scenario's seed and split, the episode index."""
    return episode_generator(scenario.seed, episode, scenario.split)


def build_world(scenario: Scenario, task: TaskDefinition, rng: np.random.Generator) -> TaskWorld:
    """The task's world with the scenario's set-up, randomisation and anomaly.

    Raises:
        UserError: The scenario's settings cannot build a world (one line, naming it).
    """
    world_cls = world_type(task.world.type).world
    try:
        return world_cls(
            task.world,
            rng,
            anomaly=scenario.anomaly,
            randomisation=scenario.randomisation,
            world=scenario.world,
            rates=scenario.rates,
            robot=scenario.robot,
            controller=scenario.controller,
            sensors=scenario.sensors,
            camera=scenario.camera,
        )
    except ValueError as err:
        raise UserError(f"scenario {scenario.name}: cannot build its world: {err}") from None


def with_sensing(scenario: Scenario, episode: int, robot: Robot) -> Robot:
    """``robot`` as the monitor reads it in ``episode``: its camera's frames delayed by the
    camera's own latency (the jitter from a seed stream of its own,
    :func:`demo.config.seeds.sensing_generator`) and the scenario's sensor faults drawn (their
    own stream, :func:`demo.config.seeds.fault_generator`); itself when the camera has no
    latency and the scenario names no fault."""
    camera = scenario.camera
    delayed = camera is not None and camera.delays_frames
    if not scenario.faults and not delayed:
        return robot
    latency = None
    if delayed:
        jitter_rng = sensing_generator(scenario.seed, episode, scenario.split)
        latency = CameraLatency(camera.latency, camera.latency_jitter, jitter_rng)
    rng = fault_generator(scenario.seed, episode, scenario.split)
    return FaultySensors(robot, draw_faults(scenario.faults, rng), rng, latency)


def build_monitor(
    settings: MonitorSettings,
    task: TaskDefinition,
    models: TaskModels,
    world: TaskWorld | None = None,
) -> Monitor:
    """The mixture-of-experts monitor named by the scenario's ``monitor`` section (an
    ``oracle`` expert reads ``world``'s truth, :mod:`demo.run.oracle`).

    With a VLM expert, torch's intra-op threads are set to ``settings.inference_threads`` (a
    process-wide setting, made here once for every command): one 80x80 frame takes about 1 ms
    on one thread, and with torch's default of one thread per core it took a median 372 ms
    beside two busy processes on a 2-core machine.
    """
    if "vlm" in settings.experts:
        torch.set_num_threads(settings.inference_threads)
    experts: dict[str, Any] = {}
    for name in settings.experts:
        if name == "gmr":
            # A scenario's alpha is the paper's one scale for both sides of eq. 5.
            if settings.alpha is None:
                alpha, alpha_normal = models.gmr.alpha, models.gmr.alpha_normal
            else:
                alpha, alpha_normal = settings.alpha, None
            experts["gmr"] = GMRExpert(
                models.gmr.models,
                alpha=alpha,
                alpha_normal=alpha_normal,
                contexts=models.gmr.contexts,
                units=models.gmr.units,
            )
        elif name == "vlm":
            experts["vlm"] = VLMExpert(
                models.vlm,
                models.expected or expected_state_tables(task.skills),
                max_frame_age=settings.max_frame_age,
            )
        elif name == "oracle":
            experts["oracle"] = make_oracle(settings.oracle, world)
    order = [n for n in settings.tie_order if n in experts]
    order += [n for n in experts if n not in order]
    health = HealthLimits(bias_force=settings.bias_force, bias_time=settings.bias_time)
    return Monitor(
        experts, fusion=settings.fusion, window=settings.window, tie_order=order, health=health
    )


@dataclass
class Rollout:
    """One episode, assembled and ready to run; close it (or use ``with``) when done."""

    world: TaskWorld
    executor: TaskExecutor
    monitor: Monitor | None
    recorder: EpisodeRecorder | None
    supervisor: SupervisorConfig
    presentation: PresentationCamera | None = None  # its .frames: the demo video's picture

    def run(self) -> Outcome:
        return self.executor.run()

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> Rollout:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class Harness:
    """What a caller attaches to the standard episode, or takes away from it.

    Attributes:
        rng: The world's generator (default :func:`episode_rng`; the training stream gives
            its own).
        monitor: Run the scenario's monitor (else the skills run unmonitored).
        record: Keep the per-tick log (:class:`demo.run.recorder.EpisodeRecorder`).
        camera_period: s between frames; ``AUTO``: the scenario camera's period when a VLM
            expert or kept frames need them, else no camera.
        hooks_post: More post-tick hooks (after the recorder), e.g. a data collector.
        time_limit: s; end the episode there (status ``timeout``), e.g. for a quick check.
        on_reaction: The executor's branch hook (``ExecutorSettings.on_reaction``), e.g. the
            open-loop twin's fork.
    """

    rng: np.random.Generator | None = None
    monitor: bool = True
    record: bool = True
    camera_period: float | None | str = AUTO
    hooks_post: Sequence[PostTickHook] = ()
    time_limit: float | None = None
    on_reaction: Callable[[], bool] | None = None


def build_rollout(
    scenario: Scenario,
    task: TaskDefinition,
    models: TaskModels,
    episode: int = 0,
    *,
    policy: str | None = None,
    options: RunOptions = RunOptions(),
    harness: Harness = Harness(),
) -> Rollout:
    """Assemble one episode of ``scenario``.

    Args:
        episode: Its index (the generator is :func:`episode_rng` unless the harness gives one).
        policy: The supervisor policy; default the scenario's (``none``: open loop).
        options: What the run keeps and renders: the monitor's frames
            (``options.keeps_frames``) and the wide presentation view at
            ``options.presentation_fps`` (the last post-tick hook; it leaves the episode
            unchanged), for the demo video.
        harness: What the caller attaches or switches off (:class:`Harness`).
    """
    supervisor = (
        scenario.supervisor if policy is None else replace(scenario.supervisor, type=policy)
    )
    rng = harness.rng if harness.rng is not None else episode_rng(scenario, episode)
    world = build_world(scenario, task, rng)
    try:
        robot = with_sensing(scenario, episode, world.robot)
        return _assemble(scenario, task, models, world, robot, supervisor, options, harness)
    except BaseException:
        world.close()
        raise


def _assemble(
    scenario: Scenario,
    task: TaskDefinition,
    models: TaskModels,
    world: TaskWorld,
    robot: Robot,
    supervisor: SupervisorConfig,
    options: RunOptions,
    harness: Harness,
) -> Rollout:
    """The monitor, recorder, presentation camera and executor around a built world, driving
    ``robot`` (the world's, or it as :func:`with_sensing` makes it)."""
    keep_frames = options.keeps_frames
    mon = build_monitor(scenario.monitor, task, models, world) if harness.monitor else None
    camera_period = harness.camera_period
    if camera_period == AUTO:
        looks = (mon is not None and "vlm" in scenario.monitor.experts) or keep_frames
        camera_period = scenario.camera.period if scenario.camera and looks else None
    recorder = (
        EpisodeRecorder(world, [s.id for s in task.skills], keep_frames, faults_of(robot))
        if harness.record
        else None
    )
    presentation = (
        PresentationCamera.for_world(world, task.world.type, options.presentation_fps)
        if options.presentation_fps is not None
        else None
    )
    settings = ExecutorSettings(
        control_steps_per_tick=scenario.rates.control_steps_per_monitor,
        camera_period=camera_period,
        hooks_pre=[world.on_tick],
        hooks_post=[
            *([recorder] if recorder else []),
            *harness.hooks_post,
            *([presentation] if presentation else []),
        ],
        time_limit=harness.time_limit,
        on_reaction=harness.on_reaction,
        reperceive=world.reperceive,
    )
    executor = TaskExecutor(
        robot,
        task.skills,
        models.dmps,
        mon,
        make_policy(supervisor),
        supervisor,
        settings,
    )
    return Rollout(world, executor, mon, recorder, supervisor, presentation)
