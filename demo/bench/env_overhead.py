"""What the Gymnasium environment costs: one episode's wall time through it against the same
episode through the rollout (the ``moe-demo run`` path).

Both sides do the same work: the scenario's monitor judges every tick and a recorder keeps
every tick's log row; open loop (no supervisor), so both run the whole task. The environment
side is :class:`demo.envs.DMPPolicy` through :class:`demo.envs.MonitorWrapper` (watch only)
around :class:`demo.envs.TaskEnv`, the rollout side :func:`demo.run.episode.run_episode` with
policy ``none``. They are timed alternately (rollout first on even repeats, the environment
first on odd ones), so that a busy neighbour slows both alike, and the figure is the median of
the per-repeat ratios. The two runs are the same episode: their logs have the same ticks, which
is checked, so a ratio never compares a short run with a long one.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from demo.envs.dmp_policy import DMPPolicy
from demo.envs.monitor_wrapper import MonitorWrapper
from demo.envs.task_env import TaskEnv
from demo.envs.ticks import tick_of, world_state_of
from demo.errors import UserError
from demo.run.episode import run_episode
from demo.run.recorder import EpisodeRecorder
from demo.run.rollout import load_inputs


class EnvOverheadError(UserError):
    """The comparison timed nothing, or not the same episode twice (one line for the command
    line; :mod:`demo.bench.benchmarks` is not imported, so that it can import this module)."""


def _env_episode(env: MonitorWrapper, policy: DMPPolicy, episode: int) -> int:
    """One episode through the environment, recorded as the rollout records it; its ticks."""
    obs, info = env.reset(options={"episode": episode})
    policy.reset()
    recorder = EpisodeRecorder(None, env.unwrapped.skill_ids)
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        for tick, decision in env.judged:
            recorder.record(tick_of(tick, decision), world_state_of(tick))
        if terminated or truncated:
            return len(recorder.rows)


def env_overhead(
    scenario: str | Path = "pouring/nominal.yaml", repeats: int = 3, episode: int = 0
) -> dict:
    """The environment's wall time per episode over the rollout's, measured ``repeats`` times.

    Returns:
        ``env_overhead_ratio`` (median of environment s / rollout s; 1.10 is 10 % more),
        ``env_overhead_ratio_spread`` ([min, max] of those ratios), the same of the process's
        CPU time (``env_overhead_cpu_ratio``, ``..._spread``: steadier than wall time beside busy
        neighbours, which take the cores but not this process's CPU seconds), ``env_episode_s`` and
        ``rollout_episode_s`` (each repeat's wall s), ``sim_seconds`` (the episode's simulated
        s), ``ticks`` and ``repeats``.

    Raises:
        EnvOverheadError: ``repeats`` below 1, an episode without a tick or a run without
            time, or the two runs of the episode differ in their ticks (then they were not the
            same episode).
    """
    if repeats < 1:
        raise EnvOverheadError(f"env overhead: repeats must be >= 1, got {repeats}")
    inputs = load_inputs(scenario)
    env = MonitorWrapper(TaskEnv(inputs.task.name, scenario), policy="none")
    policy = DMPPolicy.for_env(env)
    wall = {"env": [], "rollout": []}
    cpu = {"env": [], "rollout": []}
    ticks, sim_seconds = set(), 0.0
    try:
        for repeat in range(repeats):
            for side in ("rollout", "env") if repeat % 2 == 0 else ("env", "rollout"):
                t0, c0 = time.perf_counter(), time.process_time()
                if side == "rollout":
                    record, arrays, _ = run_episode(inputs, episode, policy="none")
                    ticks.add(len(arrays["t"]))
                    sim_seconds = record.sim_seconds
                else:
                    ticks.add(_env_episode(env, policy, episode))
                wall[side].append(time.perf_counter() - t0)
                cpu[side].append(time.process_time() - c0)
    finally:
        env.close()
    if len(ticks) != 1 or 0 in ticks:
        raise EnvOverheadError(
            f"env overhead: the runs made {sorted(ticks)} ticks; the same episode makes one "
            "number of them, more than 0"
        )
    times = [*wall["env"], *wall["rollout"], *cpu["env"], *cpu["rollout"]]
    if not all(math.isfinite(x) and x > 0.0 for x in times):
        raise EnvOverheadError(f"env overhead: a run took no time ({times}): it timed nothing")
    ratios = [e / r for e, r in zip(wall["env"], wall["rollout"], strict=True)]
    cpu_ratios = [e / r for e, r in zip(cpu["env"], cpu["rollout"], strict=True)]
    return {
        "env_overhead_ratio": float(np.median(ratios)),
        "env_overhead_ratio_spread": [min(ratios), max(ratios)],
        "env_overhead_cpu_ratio": float(np.median(cpu_ratios)),
        "env_overhead_cpu_ratio_spread": [min(cpu_ratios), max(cpu_ratios)],
        "env_episode_s": wall["env"],
        "rollout_episode_s": wall["rollout"],
        "sim_seconds": sim_seconds,
        "ticks": ticks.pop(),
        "repeats": repeats,
    }
