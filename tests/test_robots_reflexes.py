"""The arm's reflexes: a joint past the Panda datasheet's limits stops the arm and the run."""

import numpy as np
import pytest

from robots.config import PANDA_READY_Q
from robots.reflexes import PANDA_DQ_MAX, PANDA_Q_MAX, PANDA_Q_MIN, ReflexGuard

READY = list(PANDA_READY_Q)
AT_REST = [0.0] * 7


def test_the_ready_posture_at_rest_is_within_every_limit():
    assert ReflexGuard().check(READY, AT_REST, 0.0) is None
    assert all(lo < q < hi for lo, q, hi in zip(PANDA_Q_MIN, READY, PANDA_Q_MAX, strict=True))


def test_a_joint_too_fast_trips_the_velocity_reflex_and_the_first_is_kept():
    guard = ReflexGuard()
    fast = list(AT_REST)
    fast[4] = -2.7  # rad/s, joint 5's limit is 2.61
    reflex = guard.check(READY, fast, 3.2)
    assert (reflex.joint, reflex.kind, reflex.limit, reflex.t) == (5, "velocity", 2.61, 3.2)
    assert reflex.describe() == "joint 5 velocity -2.7 rad/s beyond 2.61 at 3.20 s"
    assert guard.check(READY, AT_REST, 4.0) is reflex  # the arm stays stopped


def test_a_joint_past_its_stop_trips_the_position_reflex():
    beyond = list(READY)
    beyond[3] = -0.05  # rad: joint 4 must stay below -0.0698
    reflex = ReflexGuard().check(beyond, AT_REST, 1.0)
    assert (reflex.joint, reflex.kind, reflex.limit) == (4, "position", -0.0698)


def test_the_limits_are_the_datasheets():
    assert PANDA_DQ_MAX == (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
    widths = np.array(PANDA_Q_MAX) - np.array(PANDA_Q_MIN)  # rad
    assert np.allclose(widths, [5.7946, 3.5256, 5.7946, 3.002, 5.7946, 3.77, 5.7946])


@pytest.mark.slow
def test_a_hard_push_ends_in_a_reflex_counted_as_harm(tmp_path):
    """150 N on the tool for 1 s mid-pour: the arm swings past a joint's velocity limit."""
    from pathlib import Path

    from demo.run.options import RunOptions
    from demo.run.rollout import load_inputs
    from demo.run.runner import run_pair

    repo = Path(__file__).resolve().parents[1]
    path = tmp_path / "push.yaml"
    path.write_text(
        f"extends: {repo / 'scenarios/pouring/perturbation.yaml'}\n"
        "anomaly:\n  type: perturbation\n  force: 150.0\n  duration: 1.0\n"
    )
    pair, _ = run_pair(load_inputs(path), 0, None, RunOptions(log_dir=None))
    assert pair.open.status == "reflex" and pair.open.harmed
    assert "velocity" in pair.open.reason and "beyond" in pair.open.reason
