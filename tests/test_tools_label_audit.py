"""python -m tools.label_audit: the nearest conflicting training frames (synthetic frames)."""

import numpy as np
import pytest

from tools.label_audit import conflicts, nearest


def test_nearest_finds_each_querys_closest_row_and_its_distance():
    pool = np.array([[0.0, 0.0], [3.0, 4.0], [10.0, 0.0]])
    index, dist = nearest(np.array([[2.9, 4.1], [9.0, 0.0]]), pool, chunk=1)
    assert index.tolist() == [1, 2]
    assert dist == pytest.approx([np.hypot(0.1, 0.1), 1.0], abs=1e-5)


def test_a_nominal_frame_wrongly_called_unsatisfied_is_traced_to_the_lookalike_scenario():
    rng = np.random.default_rng(0)
    d = 64
    good = 0.5 + 0.02 * rng.standard_normal((4, d))  # four nominal episodes' late frames
    # "dripping": the same picture (a drop too small to see) but labelled unsatisfied;
    # "overshoot": a visibly different picture with the same label.
    dripping = good[:2] + 0.01 * rng.standard_normal((2, d))
    overshoot = 0.9 + 0.02 * rng.standard_normal((2, d))
    result = conflicts(
        wrong=good[:1],
        wrong_episode=np.array([0]),
        nominal=good,
        nominal_episode=np.arange(4),
        labelled=np.vstack([dripping, overshoot]),
        labelled_scenario=["dripping", "dripping", "overshoot", "overshoot"],
    )
    assert result["by_scenario"] == {"dripping": 1}
    # The conflicting frame is nearer than the other nominal episodes' frames are.
    assert result["conflict_distance"] < result["nominal_distance"]


def test_no_wrong_frames_no_conflicts():
    empty = np.zeros((0, 3))
    result = conflicts(empty, np.zeros(0), empty, np.zeros(0), empty, [])
    assert result["by_scenario"] == {}
