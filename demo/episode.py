"""One episode: build the world and the monitor, run the task executor, record every tick.

The episode's generator is ``numpy.random.default_rng([scenario.seed, episode])``: the same
scenario, seed and episode give the same world, the same anomaly and the same log, which is
what makes the open-loop twin (same episode, policy ``none``) a fair comparison.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from demo.models import TaskModels
from demo.scenario import MonitorSettings, Scenario
from demo.task import TaskDefinition
from detectors import ExpectedStates, GMRExpert, Monitor, VLMExpert, majority_filter
from robots.registry import world_type
from robots.task_world import TaskWorld
from skills.executor import ExecutorSettings, TaskExecutor, Tick
from skills.supervisor import make_policy

PHASES = ("skill", "reaction", "settle")
METHODS = ("moe", "gmr", "vlm")


def episode_rng(scenario: Scenario, episode: int) -> np.random.Generator:
    """The one generator of an episode, from the scenario seed and the episode index."""
    return np.random.default_rng([scenario.seed, episode])


def build_world(scenario: Scenario, task: TaskDefinition, rng: np.random.Generator) -> TaskWorld:
    """The task's world with the scenario's set-up, randomisation and anomaly."""
    world_cls = world_type(task.world.type).world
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


def expected_states(task: TaskDefinition) -> dict[str, ExpectedStates]:
    """g(s) per skill from the task file."""
    return {
        s.id: ExpectedStates.from_table([(e.start, e.end, e.states) for e in s.expected_states])
        for s in task.skills
        if s.expected_states
    }


def build_monitor(settings: MonitorSettings, task: TaskDefinition, models: TaskModels) -> Monitor:
    """The mixture-of-experts monitor named by the scenario's ``monitor`` section."""
    experts: dict[str, Any] = {}
    for name in settings.experts:
        if name == "gmr":
            experts["gmr"] = GMRExpert(models.gmr.models, alpha=settings.alpha)
        elif name == "vlm":
            experts["vlm"] = VLMExpert(models.vlm, expected_states(task))
    order = [n for n in settings.tie_order if n in experts]
    order += [n for n in experts if n not in order]
    return Monitor(experts, fusion=settings.fusion, window=settings.window, tie_order=order)


class EpisodeRecorder:
    """A post-tick hook that keeps every tick of an episode, for the ``.npz`` log."""

    def __init__(self, world: TaskWorld, skills: list[str], keep_frames: bool = False):
        self.world = world
        self.skills = skills
        self.keep_frames = keep_frames
        self.rows: list[dict[str, float]] = []
        self.features: dict[str, list[np.ndarray]] = {}
        self.frames: list[tuple[int, np.ndarray]] = []

    def __call__(self, tick: Tick) -> None:
        row: dict[str, float] = {
            "t": tick.t,
            "skill": float(self.skills.index(tick.skill)),
            "progress": tick.progress,
            "phase": float(PHASES.index(tick.phase)),
            "ground_truth": float(self.world.ground_truth()),
        }
        decision = tick.decision
        if decision is not None:
            row["moe/raw"] = float(decision.raw)
            row["moe/anomaly"] = float(decision.anomaly)
            row["moe/confidence"] = decision.confidence
            names = list(decision.experts)
            row["moe/expert"] = (
                float(names.index(decision.expert)) if decision.expert in names else -1.0
            )
            for name, out in decision.experts.items():
                row[f"{name}/anomaly"] = float(out.anomaly)
                row[f"{name}/confidence"] = out.confidence
                for key, value in out.details.items():
                    row[f"{name}/{key}"] = float(value)
        for key, value in self.world.log_values().items():
            row[f"world/{key}"] = float(value)
        self.rows.append(row)
        for name, value in tick.observation.features.items():
            self.features.setdefault(name, []).append(np.asarray(value, float))
        if self.keep_frames and tick.observation.frame is not None:
            self.frames.append((len(self.rows) - 1, tick.observation.frame))

    def arrays(self) -> dict[str, np.ndarray]:
        """Column arrays; a value missing at some ticks (an expert abstaining) is NaN there."""
        keys = sorted({k for row in self.rows for k in row})
        out = {k: np.array([row.get(k, np.nan) for row in self.rows]) for k in keys}
        for name, values in self.features.items():
            out[f"feature/{name}"] = np.asarray(values)
        return out


def filtered_predictions(arrays: dict[str, np.ndarray], window: int) -> dict[str, np.ndarray]:
    """Each method's decision after the majority filter (restarted at every skill, as the
    monitor does): the MoE's as the monitor filtered it, each expert's own P filtered alike."""
    out = {}
    if "moe/anomaly" in arrays:
        out["moe"] = arrays["moe/anomaly"] > 0.5
    skill = arrays["skill"]
    for name in ("gmr", "vlm"):
        key = f"{name}/anomaly"
        if key not in arrays:
            continue
        raw = np.nan_to_num(arrays[key]) > 0.5
        filtered = np.zeros_like(raw)
        starts = np.flatnonzero(np.diff(skill, prepend=np.nan) != 0)
        for a, b in zip(starts, list(starts[1:]) + [len(raw)], strict=True):
            filtered[a:b] = majority_filter(raw[a:b], window)
        out[name] = filtered
    return out


@dataclass
class EpisodeResult:
    """What one run of one episode produced (a JSON line of the suite's results file)."""

    scenario: str
    task: str
    anomaly: str
    episode: int
    seed: int
    policy: str
    status: str
    reason: str
    reaction_t: float | None
    anomalous: bool
    gt_onset_t: float | None
    first_alarm_t: dict[str, float | None]
    false_alarm: bool
    harm: dict[str, float]
    harmed: bool
    success: bool
    sim_seconds: float
    wall_seconds: float
    log: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def run_episode(
    scenario: Scenario,
    task: TaskDefinition,
    models: TaskModels,
    episode: int,
    policy: str | None = None,
    log_path: Path | None = None,
    keep_frames: bool = False,
) -> tuple[EpisodeResult, dict[str, np.ndarray], list]:
    """Run one episode closed loop (or open loop with ``policy="none"``).

    Returns:
        The result, the per-tick log arrays, and the kept frames ``[(tick, frame)]``.
    """
    wall0 = time.perf_counter()
    supervisor = (
        scenario.supervisor if policy is None else replace(scenario.supervisor, type=policy)
    )
    rng = episode_rng(scenario, episode)
    world = build_world(scenario, task, rng)
    try:
        monitor = build_monitor(scenario.monitor, task, models)
        recorder = EpisodeRecorder(world, [s.id for s in task.skills], keep_frames)
        camera_period = 1.0 / scenario.camera.rate_hz if scenario.camera is not None else None
        if "vlm" not in scenario.monitor.experts and not keep_frames:
            camera_period = None  # nobody looks: do not pay 20 ms a frame
        settings = ExecutorSettings(
            monitor_period=1.0 / scenario.rates.monitor_hz,
            camera_period=camera_period,
            hooks_pre=[world.on_tick],
            hooks_post=[recorder],
        )
        executor = TaskExecutor(
            world.robot,
            task.skills,
            models.dmps,
            monitor,
            make_policy(supervisor),
            supervisor,
            settings,
        )
        outcome = executor.run()
        arrays = recorder.arrays()
        harm = world.harm()
        harmed = world.harmed()
        success = world.success() and outcome.status == "success"
        sim_seconds = world.time
    finally:
        world.close()
    preds = filtered_predictions(arrays, scenario.monitor.window)
    gt = arrays["ground_truth"] > 0.5
    t = arrays["t"]
    onset = float(t[np.argmax(gt)]) if gt.any() else None
    first = {m: (float(t[np.argmax(p)]) if p.any() else None) for m, p in preds.items()}
    result = EpisodeResult(
        scenario=scenario.name,
        task=task.name,
        anomaly=scenario.anomaly_type,
        episode=episode,
        seed=scenario.seed,
        policy=supervisor.type,
        status=outcome.status,
        reason=outcome.reason,
        reaction_t=outcome.reaction_t,
        anomalous=bool(gt.any()),
        gt_onset_t=onset,
        first_alarm_t=first,
        false_alarm=bool(preds.get("moe", np.zeros(1, bool)).any() and not gt.any()),
        harm=harm,
        harmed=harmed,
        success=success,
        sim_seconds=sim_seconds,
        wall_seconds=time.perf_counter() - wall0,
    )
    if log_path is not None:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(log_path, **arrays, **{f"pred/{m}": p for m, p in preds.items()})
        result.log = str(log_path)
    return result, arrays, recorder.frames
