"""Closed loop against its open-loop twin, and the summary of many such pairs.

Each episode runs twice with the same generator: closed loop (the scenario's supervisor, or
``--policy``) and open loop (policy ``none``). Prevention is measured on the pair: the twin shows
what would have happened.

Definitions (DESIGN.md):

* ``anomalous``: the open-loop twin's ground truth marks an anomaly at some tick;
* ``harm_bound``: the twin caused harm (spilled, or a force past the damage limit);
* ``prevented``: harm-bound pairs whose closed-loop run caused none; rate over harm-bound;
* ``false_alarms``: pairs whose twin is not anomalous but whose closed-loop supervisor acted;
  rate over the non-anomalous pairs;
* ``detection_delay_s``: per method, the mean over anomalous twins of (first filtered alarm -
  ground-truth onset), negative when early; ``missed`` counts anomalous twins never flagged;
* ``flow_stop_s``: pouring only, over closed-loop runs that reacted while the bottle was
  pouring: the time from the supervisor's decision to the last outflow (mean, max, count).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from demo.episode import METHODS, EpisodeResult, run_episode
from demo.models import TaskModels
from demo.scenario import Scenario
from demo.task import TaskDefinition


@dataclass
class EpisodePair:
    """One episode closed loop and its open-loop twin (the same run when the policy is none)."""

    closed: EpisodeResult
    open: EpisodeResult

    def to_json(self) -> dict[str, Any]:
        return {
            "scenario": self.closed.scenario,
            "episode": self.closed.episode,
            "seed": self.closed.seed,
            "policy": self.closed.policy,
            "status": self.closed.status,
            "closed": self.closed.to_json(),
            "open": self.open.to_json(),
        }


def run_pair(
    scenario: Scenario,
    task: TaskDefinition,
    models: TaskModels,
    episode: int,
    policy: str | None = None,
    log_dir: Path | None = None,
    keep_frames: bool = False,
) -> tuple[EpisodePair, list]:
    """Run an episode closed loop and open loop; returns the pair and the closed run's frames."""
    policy = policy or scenario.supervisor.type
    stem = f"{scenario.name}_ep{episode:03d}"
    closed, _, frames = run_episode(
        scenario,
        task,
        models,
        episode,
        policy,
        None if log_dir is None else log_dir / f"{stem}_{policy}.npz",
        keep_frames,
    )
    if policy == "none":
        return EpisodePair(closed, closed), frames
    open_, _, _ = run_episode(
        scenario,
        task,
        models,
        episode,
        "none",
        None if log_dir is None else log_dir / f"{stem}_none.npz",
    )
    return EpisodePair(closed, open_), frames


def load_run_inputs(
    path: str | Path, seed: int | None = None, gui: bool = False
) -> tuple[Scenario, TaskDefinition, TaskModels]:
    """A scenario file with its task and the task's trained models (what a run needs)."""
    from dataclasses import replace

    from demo.config import ConfigError
    from demo.models import load_models, models_dir
    from demo.scenario import load_scenario
    from demo.task import load_task

    scenario = load_scenario(path)
    if not scenario.task:
        raise ConfigError(str(path), "task", "missing: name the task (e.g. pouring) to run it")
    if seed is not None:
        scenario = replace(scenario, seed=seed)
    if gui:
        scenario = replace(scenario, world=replace(scenario.world, gui=True))
    task = load_task(scenario.task, relative_to=Path(path))
    models = load_models(
        task.name,
        models_dir(task.name, scenario.models),
        need_gmr="gmr" in scenario.monitor.experts,
        need_vlm="vlm" in scenario.monitor.experts,
    )
    return scenario, task, models


def _spilled(result: dict) -> float:
    """Spilled liquid (ml) of a pouring run; 0 for tasks that cannot spill."""
    return float(result["harm"].get("spilled_ml", 0.0))


def _flow_stop_s(pairs: list[dict]) -> dict | None:
    """Decision-to-last-outflow times of the closed runs that reacted during a pour."""
    stops = []
    for p in pairs:
        closed = p["closed"]
        reaction, flow_end = closed.get("reaction_t"), closed["harm"].get("flow_end_t")
        if reaction is not None and flow_end is not None and flow_end >= reaction:
            stops.append(flow_end - reaction)
    if not stops:
        return None
    return {"mean": float(np.mean(stops)), "max": float(np.max(stops)), "n": len(stops)}


def summarize(scenario: str, pairs: Iterable[dict], wall_seconds: float | None = None) -> dict:
    """The run summary from pair records (:meth:`EpisodePair.to_json` dicts)."""
    pairs = [p for p in pairs if "closed" in p]
    anomalous = [p for p in pairs if p["open"]["anomalous"]]
    harm_bound = [p for p in pairs if p["open"]["harmed"]]
    prevented = [p for p in harm_bound if not p["closed"]["harmed"]]
    nominal = [p for p in pairs if not p["open"]["anomalous"]]
    false_alarms = [
        p
        for p in nominal
        if p["closed"]["status"] == "halted"
        or (p["policy"] == "none" and p["closed"]["false_alarm"])
    ]
    delays: dict[str, float | None] = {}
    missed: dict[str, int] = {}
    for method in METHODS:
        values = []
        missed[method] = 0
        for p in anomalous:
            onset = p["open"]["gt_onset_t"]
            alarm = p["open"]["first_alarm_t"].get(method)
            if method not in p["open"]["first_alarm_t"]:
                continue
            if alarm is None:
                missed[method] += 1
            else:
                values.append(alarm - onset)
        delays[method] = float(np.mean(values)) if values else None
    n = len(pairs)
    return {
        "scenario": scenario,
        "episodes": n,
        "anomalous": len(anomalous),
        "harm_bound": len(harm_bound),
        "prevented": len(prevented),
        "prevention_rate": len(prevented) / len(harm_bound) if harm_bound else None,
        "false_alarms": len(false_alarms),
        "false_alarm_rate": len(false_alarms) / len(nominal) if nominal else None,
        "detection_delay_s": delays,
        "missed": missed,
        "task_success_rate": sum(p["closed"]["success"] for p in pairs) / n if n else None,
        "spilled_open": sum(_spilled(p["open"]) for p in pairs),
        "spilled_closed": sum(_spilled(p["closed"]) for p in pairs),
        "flow_stop_s": _flow_stop_s(pairs),
        "crashed": sum(p.get("status") in ("crashed", "diverged") for p in pairs),
        "sim_seconds": sum(
            p["closed"]["sim_seconds"]
            + (p["open"]["sim_seconds"] if p["policy"] != "none" else 0.0)
            for p in pairs
        ),
        "wall_seconds": wall_seconds
        if wall_seconds is not None
        else sum(
            p["closed"]["wall_seconds"]
            + (p["open"]["wall_seconds"] if p["policy"] != "none" else 0.0)
            for p in pairs
        ),
    }


def run_scenario(
    scenario: Scenario,
    task: TaskDefinition,
    models: TaskModels,
    episodes: int,
    policy: str | None,
    log_dir: Path | None,
    on_pair: Callable[[EpisodePair], None] | None = None,
    video_episode: int | None = None,
) -> tuple[dict, list[EpisodePair], list]:
    """Run ``episodes`` pairs in this process; returns the summary, the pairs and frames of the
    ``video_episode``'s closed-loop run."""
    t0 = time.perf_counter()
    pairs, frames = [], []
    for episode in range(episodes):
        pair, kept = run_pair(
            scenario, task, models, episode, policy, log_dir, keep_frames=episode == video_episode
        )
        if episode == video_episode:
            frames = kept
        pairs.append(pair)
        if on_pair is not None:
            on_pair(pair)
    summary = summarize(scenario.name, [p.to_json() for p in pairs], time.perf_counter() - t0)
    return summary, pairs, frames
