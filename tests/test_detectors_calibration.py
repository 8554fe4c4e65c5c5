"""Calibration: temperature scaling, the GMR's alpha, ECE, and the VLM's OOD ratio (seeded)."""

import math

import numpy as np
import pytest

from detectors.calibration import (
    FeatureDensity,
    expected_calibration_error,
    fit_gmr_alpha,
    fit_temperature,
    gmr_confidence_of,
    in_distribution_weight,
    reliability,
    softmax,
)
from detectors.gmr_expert import gmr_confidence


def _calibrated_logits(n: int, temperature: float, rng: np.random.Generator):
    """Logits whose softmax at ``temperature`` is the true class distribution, and labels
    drawn from it: ``temperature`` is the right answer."""
    z = rng.normal(0.0, 3.0, (n, 3))
    p = softmax(z, temperature)
    y = np.array([rng.choice(3, p=row) for row in p])
    return z, y


def test_temperature_scaling_recovers_an_overconfident_network():
    rng = np.random.default_rng(0)
    z, y = _calibrated_logits(20000, 2.5, rng)  # the network is 2.5x too sharp
    t = fit_temperature(z, y)
    assert t == pytest.approx(2.5, rel=0.05)
    before = softmax(z)
    after = softmax(z, t)
    ece_before = expected_calibration_error(before.max(1), before.argmax(1) == y)
    ece_after = expected_calibration_error(after.max(1), after.argmax(1) == y)
    assert ece_before > 0.1  # an overconfident softmax is far off
    assert ece_after < 0.02
    assert np.array_equal(before.argmax(1), after.argmax(1))  # verdicts unchanged


def test_ece_is_zero_for_confidences_that_are_frequencies_and_large_for_a_liar():
    rng = np.random.default_rng(1)
    conf = rng.uniform(0.0, 1.0, 50000)
    right = rng.uniform(0.0, 1.0, 50000) < conf
    assert expected_calibration_error(conf, right) < 0.01
    assert expected_calibration_error(np.full(1000, 0.95), np.arange(1000) < 600) == (
        pytest.approx(0.35)
    )
    rel = reliability(conf, right, bins=10)
    assert sum(rel["count"]) == 50000 and len(rel["edges"]) == 11


def test_gmr_alpha_is_the_one_that_made_the_verdicts():
    rng = np.random.default_rng(2)
    margin = rng.exponential(0.5, 20000)  # |epsilon - 1|
    right = rng.uniform(0.0, 1.0, 20000) < gmr_confidence_of(margin, 3.0)
    assert fit_gmr_alpha(margin, right) == pytest.approx(3.0, rel=0.08)


def test_gmr_confidence_of_the_margin_is_eq5():
    for eps in (0.2, 0.9, 1.0, 1.4, 3.0):
        _, c = gmr_confidence(eps, 2.0)
        assert gmr_confidence_of(abs(eps - 1.0), 2.0) == pytest.approx(c)


def test_feature_density_separates_a_shifted_cloud():
    rng = np.random.default_rng(3)
    means = rng.normal(0.0, 3.0, (3, 16))
    y = rng.integers(0, 3, 6000)
    h = means[y] + rng.normal(0.0, 1.0, (6000, 16))
    held = means[y[:1000]] + rng.normal(0.0, 1.0, (1000, 16))
    density = FeatureDensity.fit(h, y, held, 3)
    inside = density.ratio(means[y[:2000]] + rng.normal(0.0, 1.0, (2000, 16)))
    # the reference is the 99th percentile of 1000 held-out rows: about 99 % of new rows fall under
    assert 0.97 < float(np.mean(inside <= 1.0)) <= 1.0
    shifted = density.ratio(means[y[:2000]] + 4.0 + rng.normal(0.0, 1.0, (2000, 16)))
    assert float(np.median(shifted)) > 5.0
    again = FeatureDensity.from_dict(density.to_dict())
    assert np.allclose(again.ratio(held), density.ratio(held))


def test_the_in_distribution_weight_falls_from_full_to_zero():
    assert in_distribution_weight(0.3) == 1.0
    assert in_distribution_weight(1.0) == 1.0
    assert in_distribution_weight(1.5) == pytest.approx(0.5)
    assert in_distribution_weight(2.0) == 0.0
    assert in_distribution_weight(math.inf) == 0.0


def test_bad_calibration_input_is_refused():
    with pytest.raises(ValueError, match="logits"):
        fit_temperature(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="verdict"):
        reliability(np.zeros(3), np.zeros(2, bool))


def test_training_keeps_the_gmr_alpha_when_the_fitted_one_raises_the_held_out_ece(monkeypatch):
    import types

    import demo.training.calibrate as training

    rng = np.random.default_rng(3)
    margin = rng.uniform(0.0, 3.0, 5000)
    right = rng.random(5000) < gmr_confidence_of(margin, 2.0)  # alpha 2 is the truth
    # (margin, verdict, ground truth): every verdict an alarm, right where the truth agrees
    rows = [np.c_[margin, np.ones_like(margin), right]]
    # A fit that lands far off (eq. 5 cannot follow a non-monotone reliability, so the
    # NLL's alpha can raise the ECE): refused, alpha 2 stays.
    monkeypatch.setattr(training, "fit_gmr_alpha", lambda m, ok: 0.2)
    gmr = types.SimpleNamespace(alpha=2.0)
    report = training._calibrate_gmr(gmr, rows, before=2.0)
    assert not report["applied"] and gmr.alpha == 2.0 and report["alpha_fitted"] == 0.2
    assert report["ece_fitted"] > report["ece_before"] == report["ece_after"]
    # A fit that helps is applied: from a wrong prior of 8 to the true 2.
    monkeypatch.setattr(training, "fit_gmr_alpha", lambda m, ok: 2.0)
    gmr = types.SimpleNamespace(alpha=8.0)
    report = training._calibrate_gmr(gmr, rows, before=8.0)
    assert report["applied"] and gmr.alpha == 2.0 and report["ece_after"] < 0.05


def test_training_fits_the_normal_side_its_own_alpha_when_one_cannot_fit_both():
    """Pouring's validation ticks in miniature: normal verdicts (margins 0-1) right as often
    as eq. 5 says at alpha 4, up to 98 %, which at alpha 2 it can state only up to 88 %;
    alarms (margins 5-25) right 87 %, which a single alpha fitted to both sides would chase
    down to a scale that flattens the normal side. The normal side's own scale recovers 4
    and brings the ECE under the issue's 0.05."""
    import types

    import demo.training.calibrate as training

    rng = np.random.default_rng(4)
    n_normal, n_alarm = 8000, 1600
    normal_margin = rng.uniform(0.0, 1.0, n_normal)
    normal_right = rng.random(n_normal) < gmr_confidence_of(normal_margin, 4.0)
    alarm_margin = rng.uniform(5.0, 25.0, n_alarm)
    alarm_right = rng.random(n_alarm) < 0.87
    rows = [
        np.c_[normal_margin, np.zeros(n_normal), ~normal_right],  # right: truth normal (0)
        np.c_[alarm_margin, np.ones(n_alarm), alarm_right],  # right: truth anomalous (1)
    ]
    gmr = types.SimpleNamespace(alpha=2.0, alpha_normal=None)
    report = training._calibrate_gmr(gmr, rows, before=2.0)
    assert report["alpha_normal_applied"] and gmr.alpha_normal == report["alpha_normal"]
    assert 3.5 < gmr.alpha_normal < 4.5
    assert report["ece_after"] < 0.05 < report["ece_before"]
    # The alarms' scale is not what the normal side's fit moves.
    assert gmr.alpha == report["alpha"]


def test_the_calibration_table_reports_the_gmr_settings_applied():
    from demo.analysis.calibration import calibration_rows

    gmr = {
        "alpha": 2.0,
        "alpha_before": 2.0,
        "alpha_fitted": 0.29,
        "applied": False,
        "alpha_normal": 4.37,
        "alpha_normal_fitted": 4.37,
        "alpha_normal_applied": True,
        "ece_before": 0.141,
        "ece_fitted": 0.351,
        "ece_after": 0.035,
        "ticks": 19871,
    }
    ((_, _, before, after, setting),) = calibration_rows({"gmr": gmr})
    assert (before, after) == (0.141, 0.035)  # the ECE of what the model now applies
    assert "not applied: ECE 0.351" in setting and "normal side's 4.37" in setting
