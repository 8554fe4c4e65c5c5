"""F1@50 as the paper reads it (IoU per anomaly case) against MS-TCN's segmental F1."""

import numpy as np
import pytest

from detectors.metrics import case_f1, runs_per_anomaly, segmental_f1


def b(s: str) -> np.ndarray:
    return np.array([c == "1" for c in s])


def c(s: str) -> np.ndarray:
    return np.array([int(ch) for ch in s])


def test_a_broken_alarm_counts_once_per_case_not_as_false_positives():
    truth, pred, cases = [b("0111111110")], [b("0110110110")], [c("0000000000")]
    # IoU = 6 alarmed of 8 anomalous ticks: detected; MS-TCN sees three runs, none >= 50 %
    assert case_f1(truth, pred, cases)["f1"] == 1.0
    assert segmental_f1(truth, pred) == 0.0
    assert runs_per_anomaly(truth, pred, cases) == {
        "mean": 3.0,
        "max": 3,
        "flagged": 1,
        "anomalous": 1,
    }


def test_cases_are_skill_executions_judged_on_their_own():
    truth = [b("00001111"), b("00000000")]
    pred = [b("00000111"), b("01000000")]
    cases = [c("00001111"), c("00001111")]  # two skills per episode
    counts = case_f1(truth, pred, cases)
    # ep 0: skill 0 clean (TN), skill 1 IoU 3/4 (TP); ep 1: skill 0 alarmed (FP), skill 1 TN
    assert (counts["tp"], counts["fp"], counts["fn"], counts["tn"]) == (1, 1, 0, 2)
    assert counts["f1"] == pytest.approx(2 / 3)


def test_an_alarm_too_short_or_too_long_for_its_anomaly_is_a_miss():
    cases = [c("0000000000")]
    short = case_f1([b("0111111110")], [b("0110000000")], cases)  # IoU 2/8
    long_ = case_f1([b("0000110000")], [b("1111111111")], cases)  # IoU 2/10
    assert short["fn"] == long_["fn"] == 1 and short["f1"] == long_["f1"] == 0.0
    with pytest.raises(ValueError, match="case ids"):
        case_f1([b("01")], [b("01")], [c("00"), c("00")])
