"""An episode through the environment with the DMP policy is the ``moe-demo run`` episode: every
array of its log is equal (frames included), and so is its record; under a reaction the
environment's supervisor stops an overshoot before a spill, as the executor's does."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import demo.envs  # noqa: F401
from demo.analysis.replay import replay
from demo.envs.dmp_policy import DMPPolicy
from demo.envs.monitor_wrapper import MonitorWrapper
from demo.envs.record import RecordEpisodes
from demo.run.episode import filtered_predictions, run_episode
from demo.run.options import RunOptions
from demo.run.records import read_records
from demo.run.rollout import load_inputs


def _through_env(scenario: str, policy: str, tmp_path=None) -> RecordEpisodes:
    task = "Pouring" if "pouring" in scenario else "BoxGrasping"
    env = MonitorWrapper(gym.make(f"MoEDemo/{task}-v0", scenario=scenario), policy=policy)
    env = RecordEpisodes(
        env,
        log_dir=None if tmp_path is None else tmp_path / "logs",
        results=None if tmp_path is None else tmp_path / "results.jsonl",
    )
    act = DMPPolicy.for_env(env)
    obs, info = env.reset()
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(act(obs, info))
    env.close()
    return env


def _through_rollout(scenario: str, policy: str):
    inputs = load_inputs(scenario)
    record, arrays, _ = run_episode(inputs, 0, policy, options=RunOptions(log_frames=True))
    preds = filtered_predictions(arrays, inputs.scenario.monitor.window)
    return record, arrays | {f"pred/{m}": p for m, p in preds.items()}


def _assert_logs_equal(env_arrays: dict, rollout_arrays: dict) -> None:
    assert sorted(env_arrays) == sorted(rollout_arrays)
    differ = [
        k
        for k, a in rollout_arrays.items()
        if env_arrays[k].shape != a.shape
        or not np.array_equal(env_arrays[k], a, equal_nan=a.dtype.kind == "f")
    ]
    assert not differ, f"arrays differ: {differ}"


_SAME_FIELDS = (
    "status", "reason", "anomalous", "gt_onset_t", "first_alarm_t", "harm", "harmed",
    "success", "sim_seconds", "reaction_t", "harm_onset_t",
)  # fmt: skip


@pytest.mark.needs_models
def test_a_nominal_pour_through_the_environment_is_the_runs_episode(tmp_path):
    """Pouring nominal, episode 0, under the scenario's supervisor (retreat; it never acts):
    the 27.5 s episode's 1375 ticks, every column and frame, and the record, equal."""
    recorded = _through_env("pouring/nominal.yaml", None, tmp_path)
    record, arrays = _through_rollout("pouring/nominal.yaml", "retreat")
    _assert_logs_equal(recorded.arrays, arrays)
    assert len(arrays["t"]) == 1375 and arrays["frames"].shape == (344, 80, 80, 3)
    for name in _SAME_FIELDS:
        assert getattr(recorded.record, name) == getattr(record, name), name
    assert record.success and record.harm["spilled_ml"] == 0.0
    # the written log replays to the same decisions, and the results line reads back as a
    # pair whose twin is the run itself (its supervisor never acted)
    report = replay(recorded.record.log)
    assert report.ticks == 1375 and report.total == 0
    (line,) = read_records(tmp_path / "results.jsonl")
    assert line.pair.closed.policy == "retreat" and line.pair.open.policy == "none"
    assert line.pair.open.success and not line.pair.closed.false_alarm


@pytest.mark.slow
@pytest.mark.needs_models
def test_an_overshoot_open_loop_through_the_environment_is_the_runs_episode():
    """Overshoot, episode 0, open loop: the same spill (about 280 ml), log for log."""
    recorded = _through_env("pouring/overshoot.yaml", "none")
    record, arrays = _through_rollout("pouring/overshoot.yaml", "none")
    _assert_logs_equal(recorded.arrays, arrays)
    assert record.harm["spilled_ml"] > 100.0  # ml
    for name in _SAME_FIELDS:
        assert getattr(recorded.record, name) == getattr(record, name), name


@pytest.mark.slow
@pytest.mark.needs_models
def test_a_box_grasp_through_the_environment_is_the_runs_episode():
    recorded = _through_env("box_grasping/nominal.yaml", None)
    record, arrays = _through_rollout("box_grasping/nominal.yaml", "retreat")
    _assert_logs_equal(recorded.arrays, arrays)
    assert record.success


@pytest.mark.slow
@pytest.mark.needs_models
def test_the_wrappers_retreat_stops_an_overshoot_before_a_spill_as_the_executors_does(tmp_path):
    """The reaction starts up to one step (10 ms) after the executor's, so the logs differ
    from the reaction on; what it prevents does not: both spill nothing, the twin spills."""
    recorded = _through_env("pouring/overshoot.yaml", "retreat", tmp_path)
    record, _ = _through_rollout("pouring/overshoot.yaml", "retreat")
    ours = recorded.record
    assert ours.status == record.status == "halted"
    assert ours.reason == record.reason
    assert ours.harm["spilled_ml"] == record.harm["spilled_ml"] == 0.0  # ml
    assert 0.0 <= ours.reaction_t - record.reaction_t <= 0.01 + 1e-9  # s: one step at most
    assert recorded.pair.open.harm["spilled_ml"] > 100.0  # ml: the open-loop twin spills
    (line,) = read_records(tmp_path / "results.jsonl")
    assert line.pair.open.harmed and not line.pair.closed.harmed


@pytest.mark.needs_models
def test_a_bottle_heavier_than_any_taught_is_halted_as_unfamiliar_as_the_run_halts_it():
    """The wrapper's stop on an unfamiliar setup: at the same tick (0.1 s), for the same
    reason (the held weight 0.15 N beyond the taught range), as the executor's."""
    recorded = _through_env("unfamiliar/pouring/heavy_bottle.yaml", None).record
    record, _ = _through_rollout("unfamiliar/pouring/heavy_bottle.yaml", None)
    assert recorded.status == record.status == "halted"
    assert recorded.reason == record.reason
    assert recorded.reason.startswith("halt on an unfamiliar setup: gmr weight (held_weight)")
    assert recorded.unfamiliar == record.unfamiliar and recorded.reaction_expert == "gmr"
    assert recorded.reaction_t == record.reaction_t  # s
    assert not recorded.false_alarm and recorded.harm["spilled_ml"] == 0.0
