"""The supervisor's reactions end to end with the shipped models: how fast a retreat stops
the flow, and a force overload stopped before it builds up (seeded, physical outcomes)."""

from pathlib import Path

import numpy as np
import pytest

from demo.run.rollout import load_inputs
from demo.run.runner import run_pair

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.needs_models
def test_retreat_stops_the_flow_within_0_3_s_of_the_decision(tmp_path):
    # A glass pulled away mid-pour: the reaction comes while the juice is flowing (a stop
    # before the glass moves would leave no flow to stop; the first assertion rules it out).
    path = REPO / "scenarios/pouring/glass_moved_mid_pour.yaml"
    inputs = load_inputs(path)
    pair, _ = run_pair(inputs, episode=1)
    twin, closed = pair.open, pair.closed
    assert closed.status == "halted" and closed.reaction_t > twin.gt_onset_t
    # The pouring scenarios' motion limits start the un-tilt briskly: the bottle is back under
    # its pouring tilt within 0.3 s (with the defaults, 6 rad/s^2 and 60 rad/s^3: 0.22-0.32 s).
    assert 0.0 <= closed.hazard_end_t - closed.reaction_t < 0.3
    assert closed.harm["spilled_ml"] < 0.5 * twin.harm["spilled_ml"]


@pytest.mark.needs_models
def test_locked_slides_are_flagged_by_the_force_expert_and_halted(tmp_path):
    inputs = load_inputs(REPO / "scenarios/box_grasping/slides_locked.yaml")
    pair, _ = run_pair(inputs, episode=0)
    twin, closed = pair.open, pair.closed
    assert twin.harm["peak_force"] > 80.0  # pushing on blocked slides overloads them
    # The GMR's force modality confirms within 0.5 s of the first slide contact.
    assert 0.0 <= twin.first_alarm_t["gmr"] - twin.gt_onset_t <= 0.5
    assert closed.status == "halted"
    # Retreating before the press builds up keeps the sustained force under the damage limit;
    # only the first touch's one-millisecond impact (the same in both runs) passes it.
    assert closed.harm["peak_force"] < 80.0 < twin.harm["peak_force"]
    assert closed.harm["peak_force"] < 0.5 * twin.harm["peak_force"]


@pytest.mark.slow  # determinism of the worlds is tested in the fast world tests
@pytest.mark.needs_models
def test_same_seed_same_log(tmp_path):
    inputs = load_inputs(REPO / "scenarios/box_grasping/nominal.yaml")
    from demo.run.episode import run_episode

    a, log_a, _ = run_episode(inputs, 3, policy="none")
    b, log_b, _ = run_episode(inputs, 3, policy="none")
    assert a.status == b.status
    for key in log_a:
        np.testing.assert_array_equal(log_a[key], log_b[key], err_msg=key)
