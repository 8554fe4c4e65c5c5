"""The recover policy end to end with the shipped models (seeded, physical outcomes): an
overshooting pour stopped, retried at the glass found again and finished without a spill; a
locked-slide grasp tried three times under the force limit and abandoned at the safe pose."""

from pathlib import Path

import numpy as np
import pytest

from demo.run.options import RunOptions
from demo.run.rollout import load_inputs
from demo.run.runner import run_pair

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.needs_models
def test_an_overshooting_pour_is_stopped_retried_at_the_glass_and_finished(tmp_path):
    inputs = load_inputs(REPO / "scenarios/pouring/overshoot.yaml")
    pair, _ = run_pair(inputs, 0, "recover", RunOptions(log_dir=tmp_path))
    twin, closed = pair.open, pair.closed
    assert twin.harm["spilled_ml"] > 100.0  # open loop the stream misses the glass
    assert closed.reaction_t < twin.gt_onset_t  # stopped before the first drop fell
    assert closed.status == "success" and closed.success and closed.retries == 1
    assert closed.harm["spilled_ml"] == 0.0
    log = np.load(closed.log)
    assert log["world/poured_fraction"][-1] >= 0.9  # the juice is in the glass
    # The juice flowed only after the retry began, aimed at the glass found again. (The retry
    # may be of the approach, which already heads for the wrong spot, or of the pour.)
    assert set(np.unique(log["attempt"])) == {0, 1}
    retry_start = log["t"][log["attempt"] == 1][0]
    assert log["world/glass_ml"][log["t"] < retry_start].max() == 0.0
    assert log["world/glass_ml"][-1] > 200.0


@pytest.mark.needs_models
def test_locked_slides_are_tried_under_the_force_limit_then_abandoned_at_the_safe_pose(tmp_path):
    inputs = load_inputs(REPO / "scenarios/box_grasping/slides_locked.yaml")
    max_retries = inputs.scenario.supervisor.max_retries
    pair, _ = run_pair(inputs, 0, "recover", RunOptions(log_dir=tmp_path))
    closed = pair.closed
    assert closed.status == "aborted" and closed.outcome == "aborted_after_retries"
    assert closed.retries == max_retries
    # Every try pressed on the blocked slides and was stopped before the press built up: the
    # sustained contact force stayed under the 80 N damage limit throughout.
    assert closed.harm["peak_force"] < 80.0 < pair.open.harm["peak_force"]
    log = np.load(closed.log)
    tries = np.unique(log["attempt"][log["phase"] == 0])
    assert tries.tolist() == list(range(max_retries + 1))
    # It ends at rest at the push's retreat pose, 12 cm above the box's centre plane and
    # backed off its wall (task file), in the box frame.
    task = inputs.task
    retreat = next(s for s in task.skills if s.id == "push_down").retreat
    np.testing.assert_allclose(log["feature/pos_rel"][-1], retreat.position, atol=5e-3)
