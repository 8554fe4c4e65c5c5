"""The project's episode logs and records of episodes run through a monitored environment.

Around a :class:`demo.envs.MonitorWrapper`, every tick the monitor judged becomes a row of the
per-tick log, with the world's state at that tick (:class:`demo.run.recorder.EpisodeRecorder`,
the columns ``moe-demo run`` writes). When an episode ends its log (with each method's
filtered decision; with ``log_frames`` also the frames and the monitor settings, which
``moe-demo replay`` needs) is written to ``log_dir/STEM_POLICY.npz`` as the runner names its
logs, and its :class:`~demo.run.records.EpisodeRecord` is appended to ``results`` as a suite's
results line (a :class:`~demo.run.records.JobRecord`), which ``moe-demo facts`` and
``moe-demo report`` read.

A results line pairs the run with its open-loop twin. A run whose supervisor never acted is
its own twin (the two are the same run until the supervisor acts); for a run that reacted the
twin is the same episode run open loop through the rollout (policy ``none``), which is the
environment's open-loop run log for log. That costs one more episode.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from demo.envs.ticks import tick_of, world_state_of
from demo.run.episode import (
    Ending,
    episode_record,
    filtered_predictions,
    log_meta,
    run_episode,
    write_log,
)
from demo.run.options import RunOptions
from demo.run.recorder import EpisodeRecorder
from demo.run.records import EpisodePair, EpisodeRecord, JobRecord, append_record
from demo.run.rollout import RunInputs
from demo.run.runner import log_stem
from robots.faults import faults_of


class RecordEpisodes(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Keeps and writes each episode's log and record (module docstring).

    Args:
        env: A :class:`demo.envs.MonitorWrapper`, or a wrapper around one.
        log_dir: Where the ``.npz`` logs go (None: none written; :attr:`arrays` keeps it).
        results: A JSON-lines results file to append each episode's line to (None: none).
        log_frames: Keep the monitor's frames and settings in the log (for ``replay``).

    Attributes:
        arrays: The last finished episode's log columns (with ``pred/METHOD``).
        record: Its :class:`~demo.run.records.EpisodeRecord`.
        pair: It beside its open-loop twin (written to ``results``).

    Raises:
        ValueError: ``env`` has no monitor wrapper (there are no decisions to record).
    """

    def __init__(
        self,
        env: gym.Env,
        log_dir: str | Path | None = None,
        results: str | Path | None = None,
        log_frames: bool = True,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, log_dir=log_dir, results=results, log_frames=log_frames
        )
        super().__init__(env)
        try:
            self._monitored = env.get_wrapper_attr("judged") is not None
        except AttributeError:
            raise ValueError(
                "RecordEpisodes records the monitor's decisions: wrap a MonitorWrapper"
            ) from None
        self.log_dir = None if log_dir is None else Path(log_dir)
        self.results = None if results is None else Path(results)
        self.log_frames = log_frames
        self.arrays: dict[str, np.ndarray] | None = None
        self.record: EpisodeRecord | None = None
        self.pair: EpisodePair | None = None
        self._recorder: EpisodeRecorder | None = None

    def reset(self, **kwargs: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        base = self.env.unwrapped
        self._recorder = EpisodeRecorder(
            None, base.skill_ids, self.log_frames, faults_of(base.robot)
        )
        self._wall0 = time.perf_counter()
        return obs, info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        for tick, decision in self.env.get_wrapper_attr("judged"):
            self._recorder.record(tick_of(tick, decision), world_state_of(tick))
        if terminated or truncated:
            self._finish(time.perf_counter() - self._wall0)
        return obs, reward, terminated, truncated, info

    def _inputs(self) -> RunInputs:
        """The run's inputs as the rollout knows them: the scenario at the episode's seed,
        its models the monitor wrapper's."""
        base = self.env.unwrapped
        models = self.env.get_wrapper_attr("models")
        directory = self.env.get_wrapper_attr("models_directory")
        scenario = replace(base.scenario, seed=base.seed_value, models=str(directory))
        return RunInputs(scenario, base.task, models)

    def _finish(self, wall: float) -> None:
        """The episode ended: its log, record and results line."""
        base, inputs = self.env.unwrapped, self._inputs()
        policy = self.env.get_wrapper_attr("policy")
        arrays = self._recorder.arrays()
        if self.log_frames:
            arrays |= self._recorder.frame_arrays()
        preds = filtered_predictions(arrays, inputs.scenario.monitor.window)
        ending = Ending.of(base.world, base.outcome, faults_of(base.robot))
        record = episode_record(inputs, base.episode, policy, ending, arrays, preds, wall)
        stem = log_stem(inputs, base.episode)
        if self.log_dir is not None:
            path = self.log_dir / f"{stem}_{policy}.npz"
            meta = log_meta(inputs, base.episode, policy) if self.log_frames else {}
            write_log(path, arrays | meta, preds)
            record.log = str(path)
        self.arrays = arrays | {f"pred/{m}": p for m, p in preds.items()}
        self.record = record
        self.pair = EpisodePair(record, self._twin(inputs, record, stem))
        if self.results is not None:
            self.results.parent.mkdir(parents=True, exist_ok=True)
            line = JobRecord(
                inputs.scenario.name,
                str(base.scenario_path),
                base.episode,
                policy,
                wall,
                pair=self.pair,
                split=inputs.scenario.split,
            )
            append_record(self.results, line)

    def _twin(self, inputs: RunInputs, record: EpisodeRecord, stem: str) -> EpisodeRecord:
        """The run's open-loop twin (module docstring)."""
        twin_log = None if self.log_dir is None else self.log_dir / f"{stem}_none.npz"
        if record.reaction_t is None:
            if twin_log is not None and record.log is not None and record.policy != "none":
                twin_log.write_bytes(Path(record.log).read_bytes())
            log = None if twin_log is None or record.log is None else str(twin_log)
            return replace(record, policy="none", wall_seconds=0.0, log=log)
        twin, _, _ = run_episode(
            inputs, record.episode, "none", twin_log, options=RunOptions(log_frames=self.log_frames)
        )
        return twin
