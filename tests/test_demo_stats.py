"""Rates with 95 % Wilson intervals, spreads of delays, and goals judged by the interval."""

from types import SimpleNamespace

import pytest

from demo.analysis.expectations import judge, unmet_text
from demo.analysis.stats import spread, wilson
from demo.config.scenario import Expectations


def test_wilson_intervals_match_the_published_values():
    # Newcombe (1998), table I: 15/148 -> 0.0624-0.1605; 0/20 -> 0-0.1611
    assert wilson(15, 148).low == pytest.approx(0.0624, abs=1e-4)
    assert wilson(15, 148).high == pytest.approx(0.1605, abs=1e-4)
    assert (wilson(0, 20).low, wilson(0, 20).high) == (0.0, pytest.approx(0.1611, abs=1e-4))
    assert wilson(19, 20).low == pytest.approx(0.7639, abs=1e-4)


def test_an_interval_is_symmetric_in_successes_and_failures_and_empty_without_trials():
    for k in range(0, 51, 7):
        a, b = wilson(k, 50), wilson(50 - k, 50)
        assert a.low == pytest.approx(1.0 - b.high) and a.high == pytest.approx(1.0 - b.low)
        assert a.low <= a.value <= a.high
    assert wilson(0, 0) is None
    with pytest.raises(ValueError, match="k=3"):
        wilson(3, 2)


def test_fifty_clean_episodes_cannot_show_a_false_alarm_rate_under_six_percent():
    assert wilson(0, 50).high > 0.06 > wilson(0, 61).high


def test_delay_spread_gives_the_median_quartiles_and_range_in_seconds():
    s = spread([0.4, -0.2, 0.1, 0.3])
    assert s["median"] == pytest.approx(0.2) and (s["min"], s["max"]) == (-0.2, 0.4)
    assert s["q25"] == pytest.approx(0.025) and s["q75"] == pytest.approx(0.325)
    assert spread([]) is None


def _summary(prevented, harm_bound, false_alarms=None, nominal=None):
    """A summary with only the rates a goal reads set (the rest is not looked at)."""

    def ci(k, n):
        return None if n is None else wilson(k, n)

    return SimpleNamespace(
        scenario="s",
        prevention=ci(prevented, harm_bound),
        false_alarm=ci(false_alarms, nominal),
        nominal_success=None,
    )


def test_a_goal_is_met_missed_or_not_shown_by_where_its_interval_lies():
    goal = Expectations(prevention_rate=0.85, false_alarm_rate=0.06)
    (met,) = judge(goal, _summary(50, 50))  # [0.93, 1]: clears 0.85
    (open_,) = judge(goal, _summary(19, 20))  # [0.76, 0.99]: straddles it
    (missed,) = judge(goal, _summary(5, 20))  # [0.11, 0.47]: all below
    assert (met.status, open_.status, missed.status) == ("met", "not shown", "missed")
    fa = judge(Expectations(false_alarm_rate=0.06), _summary(50, 50, 0, 100))
    assert [v.status for v in fa] == ["met"]  # 0/100: upper bound 3.7 %
    assert unmet_text([met]).startswith("all 1 goals")
    assert "s: prevention 5/20 25% [11-47] against at least 85%: missed" in unmet_text([missed])


def test_a_goal_without_its_rate_does_not_apply():
    # an anomaly scenario inherits the nominal file's false-alarm goal but has no nominal pair
    assert judge(Expectations(false_alarm_rate=0.02), _summary(3, 4)) == []
