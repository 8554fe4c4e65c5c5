"""The closed loop end to end with the shipped models: short, seeded, physical outcomes."""

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from demo.run.episode import run_episode
from demo.run.options import RunOptions
from demo.run.rollout import load_inputs
from demo.run.runner import run_pair
from demo.run.twin import fork_available

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.needs_models
def test_overshoot_is_detected_before_the_spill_and_retreat_prevents_it(tmp_path):
    inputs = load_inputs(REPO / "scenarios/pouring/overshoot.yaml")
    pair, _ = run_pair(inputs, episode=0, options=RunOptions(log_dir=tmp_path))
    twin, closed = pair.open, pair.closed
    assert twin.harmed and twin.harm["spilled_ml"] > 10.0  # open loop: juice on the table
    assert twin.first_alarm_t["moe"] is not None
    assert twin.first_alarm_t["moe"] < twin.gt_onset_t  # negative detection delay
    assert closed.status == "halted" and closed.policy == "retreat"
    assert closed.harm["spilled_ml"] == 0.0  # prevented
    log = dict(np.load(closed.log))
    assert np.isfinite(log["gmr/confidence"]).all()
    assert set(log["phase"]) >= {0.0, 1.0}  # a skill phase, then the reaction
    # Until the supervisor acts the closed run is its twin, bit for bit: why run_pair does not
    # simulate the twin of a run that never reacted.
    twin_log = dict(np.load(twin.log))
    before = log["t"] < closed.reaction_t - 1e-9
    assert before.sum() >= 50  # a second at 50 Hz (the reaction comes in the approach)
    for key, values in log.items():
        if values.shape[:1] == log["t"].shape:
            np.testing.assert_array_equal(values[before], twin_log[key][: before.sum()], key)


@pytest.mark.needs_models
@pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork here")
def test_the_twin_forked_at_the_reaction_is_the_twin_simulated_from_the_start(tmp_path):
    """run_pair forks the open-loop twin off the closed run when it reacts (demo.run.twin): the
    forked twin's record and log equal those of the open-loop run simulated on its own."""
    inputs = load_inputs(REPO / "scenarios/box_grasping/slides_locked.yaml")
    torch.set_num_threads(inputs.scenario.monitor.inference_threads)  # as the monitor does
    assert fork_available(gui=False)
    pair, _ = run_pair(inputs, episode=0, options=RunOptions(log_dir=tmp_path))
    assert pair.closed.reaction_t is not None and pair.open.policy == "none"
    alone, arrays, _ = run_episode(inputs, 0, "none")
    forked, alone_json = pair.open.to_json(), alone.to_json()
    for key in ("wall_seconds", "log"):
        forked.pop(key), alone_json.pop(key)
    assert forked == alone_json
    log = dict(np.load(pair.open.log))
    for key, values in arrays.items():
        np.testing.assert_array_equal(log[key], values, key)


@pytest.mark.needs_models
def test_a_push_that_spills_open_loop_is_caught_by_force_and_the_retreat_prevents_the_spill():
    # Episode 8: a hand's push building up over a few tenths of a second knocks the stream off
    # the glass open loop. The wrist force confirms it within 0.2 s (the 8-tick filter at the
    # pouring monitor's 50 Hz needs 5 anomalous ticks), before the juice misses.
    inputs = load_inputs(REPO / "scenarios/pouring/perturbation.yaml")
    pair, _ = run_pair(inputs, episode=8)
    twin, closed = pair.open, pair.closed
    assert twin.harmed and twin.harm["spilled_ml"] > 5.0
    assert closed.status == "halted" and "gmr" in closed.reason
    assert 0.0 < closed.reaction_t - twin.gt_onset_t <= 0.2
    assert closed.harm["spilled_ml"] == 0.0


@pytest.mark.slow
@pytest.mark.needs_models
def test_nominal_pour_succeeds_without_an_alarm(tmp_path):
    inputs = load_inputs(REPO / "scenarios/pouring/nominal.yaml")
    pair, _ = run_pair(inputs, episode=0, policy="none")
    assert pair.closed.status == "success"
    assert pair.closed.success and not pair.closed.harmed
    assert pair.closed.first_alarm_t["moe"] is None
