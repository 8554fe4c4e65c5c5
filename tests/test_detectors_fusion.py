"""Fusion rules, the majority filter and the Monitor with toy experts."""

import numpy as np
import pytest

from detectors import ExpertOutput, MajorityFilter, Monitor, Observation, majority_filter
from detectors.fusion import get_fusion, weighted_vote, winner_takes_all


def out(anomaly, c):
    return ExpertOutput(anomaly=anomaly, confidence=c)


def test_wta_highest_confidence_and_ties_by_order():
    o = {"vlm": out(False, 0.6), "gmr": out(True, 0.8)}
    assert winner_takes_all(o, ("vlm", "gmr")) == (True, 0.8, "gmr")
    tie = {"vlm": out(False, 0.7), "gmr": out(True, 0.7)}
    assert winner_takes_all(tie, ("vlm", "gmr")) == (False, 0.7, "vlm")  # C_VLM >= C_GMM
    assert winner_takes_all(tie, ("gmr", "vlm")) == (True, 0.7, "gmr")
    three = {"a": out(False, 0.2), "b": out(True, 0.9), "c": out(False, 0.9)}
    assert winner_takes_all(three, ("c", "a", "b"))[2] == "c"


def test_weighted_vote_by_hand():
    o = {"vlm": out(False, 0.6), "gmr": out(True, 0.7), "x": out(True, 0.2)}
    # w_anom = 0.9 / 1.5 = 0.6 > 0.5 -> anomaly, confidence 0.6, most confident voter gmr.
    a, c, who = weighted_vote(o, ("vlm", "gmr", "x"))
    assert a and c == pytest.approx(0.6) and who == "gmr"
    tie = {"vlm": out(False, 0.5), "gmr": out(True, 0.5)}
    assert weighted_vote(tie, ("vlm", "gmr"))[0] is False
    none = {"vlm": ExpertOutput.abstain(), "gmr": ExpertOutput.abstain()}
    assert weighted_vote(none, ("vlm", "gmr")) == (False, 0.0, "vlm")


def test_unknown_fusion_lists_valid_names():
    with pytest.raises(ValueError, match=r"unknown fusion rule 'max'.*winner_takes_all"):
        get_fusion("max")


def test_majority_filter_strict_majority_and_warmup():
    f = MajorityFilter(8)
    got = [f(r) for r in [1, 1, 1, 1, 1, 0, 0, 0, 0, 0]]
    # Five anomalous ticks are needed even before the window fills; 4 of 8 is normal.
    assert got == [False, False, False, False, True, True, True, True, False, False]
    raw = np.random.default_rng(0).random(200) < 0.5
    g = MajorityFilter(8)
    np.testing.assert_array_equal(majority_filter(raw, 8), [g(r) for r in raw])
    with pytest.raises(ValueError, match="window"):
        MajorityFilter(0)


class Toy:
    """A third-party expert: anomalous when feature 'x' > 0."""

    def __init__(self, name, conf):
        self.name, self.conf, self.resets = name, conf, []

    def reset(self, skill):
        if skill not in ("a", "b"):
            raise ValueError(f"unknown skill {skill!r}")
        self.resets.append(skill)

    def step(self, obs):
        return ExpertOutput(anomaly=bool(obs.features["x"][0] > 0), confidence=self.conf)


def obs(x, skill="a", frame=None, progress=0.5):
    return Observation(0.0, skill, "d", progress, {"x": np.array([x])}, frame)


def test_monitor_fuses_filters_and_resets():
    mon = Monitor({"gmr": Toy("gmr", 0.9), "other": Toy("other", 0.1)})
    assert mon.tie_order == ("gmr", "other")
    mon.reset("a")
    ds = [mon.step(obs(1.0)) for _ in range(5)]
    assert all(d.raw for d in ds) and [d.anomaly for d in ds] == [False] * 4 + [True]
    assert ds[-1].expert == "gmr" and set(ds[-1].experts) == {"gmr", "other"}
    mon.reset("b")
    assert not mon.step(obs(1.0, skill="b")).anomaly  # the filter restarted


def test_monitor_bad_input():
    mon = Monitor({"t": Toy("t", 0.5)}, fusion="weighted")
    with pytest.raises(ValueError, match="unknown skill 'zz'"):
        mon.reset("zz")
    mon.reset("a")
    with pytest.raises(ValueError, match="'x' contains NaN"):
        mon.step(obs(np.nan))
    with pytest.raises(ValueError, match="uint8"):
        mon.step(obs(0.0, frame=np.zeros((4, 4, 3), np.float32)))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        mon.step(obs(0.0, frame=np.zeros((4, 4), np.uint8)))
    with pytest.raises(ValueError, match="progress"):
        mon.step(obs(0.0, progress=1.5))
    with pytest.raises(ValueError, match="tie_order"):
        Monitor({"t": Toy("t", 0.5)}, tie_order=("t", "u"))
    with pytest.raises(ValueError, match="unknown fusion rule"):
        Monitor({"t": Toy("t", 0.5)}, fusion="nope")


def test_a_gmr_alarm_decides_whatever_the_vlm_says_and_a_vlm_alarm_still_needs_eq_8():
    from detectors.fusion import get_fusion

    rule = get_fusion("gmr_alarm_first")
    order = ("vlm", "gmr")
    push = {"vlm": ExpertOutput(False, 0.95), "gmr": ExpertOutput(True, 0.6)}
    assert rule(push, order) == (True, 0.6, "gmr")  # eq. 8 would say normal (the VLM's 0.95)
    vlm_error = {"vlm": ExpertOutput(True, 0.7), "gmr": ExpertOutput(False, 0.9)}
    assert rule(vlm_error, order)[0] is False  # the GMR's confident normal still outvotes it
    assert rule({"vlm": ExpertOutput(True, 0.7)}, ("vlm",))[0] is True  # no GMR: eq. 8
