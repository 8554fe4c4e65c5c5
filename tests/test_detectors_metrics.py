"""Metrics on hand-made sequences; the answers were worked out by hand."""

import math

import numpy as np
import pytest

from detectors.metrics import detection_delay, early_warnings, frame_scores, segmental_f1


def b(s):
    return np.array([c == "1" for c in s])


def test_frame_scores_pooled():
    # TP=2, FP=1, FN=1, TN=4 over two episodes.
    truth = [b("0110"), b("0010")]
    pred = [b("0100"), b("1010")]
    s = frame_scores(truth, pred)
    assert s["acc"] == pytest.approx(6 / 8)
    assert s["pre"] == pytest.approx(2 / 3) and s["rec"] == pytest.approx(2 / 3)
    assert s["f1"] == pytest.approx(2 / 3)


def test_no_gt_anomaly():
    s = frame_scores([b("0000")], [b("0000")])
    assert s == {"acc": 1.0, "pre": 0.0, "rec": 0.0, "f1": 0.0}
    d = detection_delay([b("0000")], [b("0100")], dt=0.05)
    assert d["per_episode"] == [None] and d["missed"] == 0 and math.isnan(d["mean_s"])
    assert segmental_f1([b("0000")], [b("0110")]) == 0.0  # one FP, nothing to find


def test_early_detection_gives_negative_delay_and_misses_are_counted():
    truth = [b("00001111"), b("00011000"), b("00110000")]
    pred = [b("01000011"), b("00000110"), b("00000000")]
    d = detection_delay(truth, pred, dt=0.1)
    assert d["per_episode"][0] == pytest.approx(-0.3)  # first pred tick 1, GT onset 4
    assert d["per_episode"][1] == pytest.approx(0.2)
    assert d["per_episode"][2] is None and d["missed"] == 1
    assert d["mean_s"] == pytest.approx(-0.05)


def test_early_warnings_are_the_false_positives_before_an_episodes_onset():
    # Episode 0: alarm ticks 1-2 before the onset at 4 (early), 6-7 true. Episode 1: tick 7
    # after the anomaly ended is a plain false positive. Episode 2 has no anomaly: its alarm
    # is a false alarm, never an early warning.
    truth = [b("00001111"), b("00011000"), b("00000000")]
    pred = [b("01100011"), b("00011001"), b("00100000")]
    w = early_warnings(truth, pred)
    assert (w["fp"], w["early"]) == (4, 2)
    assert w["share"] == pytest.approx(0.5)
    # TP 4, FN 2 (ticks 4-5 of episode 0), FP 4 of which 2 early: F1 = 8 / (8 + 2 + 2).
    assert w["f1_early_ok"] == pytest.approx(8 / 12)
    assert frame_scores(truth, pred)["f1"] == pytest.approx(8 / 14)


def test_early_warnings_without_false_positives():
    w = early_warnings([b("0011")], [b("0011")])
    assert (w["fp"], w["early"]) == (0, 0) and math.isnan(w["share"])
    assert w["f1_early_ok"] == pytest.approx(1.0)


def test_segmental_f1_two_gt_segments():
    # GT segments [2,5) and [8,10); preds [2,5) (IoU 1, TP) and [9,12) (IoU 1/4, FP).
    truth = [b("001110001100")]
    pred = [b("001110000111")]
    # TP=1, FP=1, FN=1 -> P = R = 1/2 -> F1 = 1/2.
    assert segmental_f1(truth, pred) == pytest.approx(0.5)
    assert segmental_f1(truth, pred, overlap=0.25) == pytest.approx(1.0)


def test_segmental_f1_prediction_overlapping_two_gt_segments():
    # GT [1,3) and [5,7); one pred [1,7): IoU 2/6 with each -> FP; both GT segments FN.
    assert segmental_f1([b("01100110")], [b("01111110")]) == 0.0
    # At overlap 0.3 it matches the first GT (TP); the second stays FN: P=1, R=1/2 -> 2/3.
    assert segmental_f1([b("01100110")], [b("01111110")], overlap=0.3) == pytest.approx(2 / 3)


def test_segmental_f1_sums_over_episodes():
    truth = [b("0110"), b("0110")]
    pred = [b("0110"), b("0000")]
    # TP=1, FP=0, FN=1 -> P=1, R=1/2 -> F1=2/3.
    assert segmental_f1(truth, pred) == pytest.approx(2 / 3)


def test_length_mismatch_raises():
    with pytest.raises(ValueError, match="episode 0"):
        frame_scores([b("01")], [b("011")])
    with pytest.raises(ValueError, match="dt"):
        detection_delay([b("01")], [b("01")], dt=0)
