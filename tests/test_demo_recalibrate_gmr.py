"""The GMR calibration rows that training collects in worker processes (the pickling bug)."""

import pytest

from demo.recalibrate_gmr import recalibrate


@pytest.mark.slow
def test_box_grasping_gmr_verdicts_on_its_validation_episodes_are_mostly_right():
    # With the pickled GMR conditioning every tick on a zero input the shipped box models'
    # rows were right on 72 % of the 1894 ticks; with the fix on 89.5 % (2026-12-19); the
    # models of 67d9203 (trained again on this machine) take 1895 ticks, 89.7 % right.
    calibration = recalibrate("box_grasping", workers=2, write=False)
    assert calibration["ticks"] == 1895  # the 9 validation episodes at 20 Hz
    assert calibration["verdicts_right"] > 0.85
    assert calibration["ece_after"] <= calibration["ece_before"]
