"""The wrist checked against the arm's own estimate of the same force: a bias that drifts is
named, a force that both readings see is not; the simulated arm's joint-torque estimate."""

import numpy as np
import pytest

from demo.bench.controller_checks import make_sim
from detectors import Observation
from detectors.sensor_health import HealthLimits, SensorHealth
from robots.disturbance import ExternalForce

TICK = 0.02  # s, 50 Hz monitor
WEIGHT = np.array([0.0, 0.0, -3.0])  # N, a held object's weight
LIMITS = HealthLimits(bias_force=0.5, bias_time=0.2)


def observations(n, *, wrist=None, real=None, noise=0.1, with_arm=True):
    """A held object at rest, each reading with its own noise (N); ``real(t)`` adds a force
    both readings see, ``wrist(t)`` a bias only the wrist reads."""
    rng = np.random.default_rng(0)
    for i in range(n):
        t = i * TICK
        true = WEIGHT + (0.0 if real is None else real(t))
        features = {"force": true + rng.normal(0.0, noise, 3)}
        if wrist is not None:
            features["force"] = features["force"] + wrist(t)
        if with_arm:
            features["arm_force"] = true + rng.normal(0.0, noise, 3)
        yield Observation(t=t, skill="pour", description="pour", progress=0.0, features=features)


def bias_reports(stream, limits=LIMITS):
    """(t, amount in N) of every tick that names the wrist off the arm's estimate."""
    health = SensorHealth(limits)
    return [
        (obs.t, fault.amount)
        for obs in stream
        for fault in health.check(obs)
        if fault.reason == "off the arm's estimate"
    ]


def drift(rate, start, end=np.inf):
    """A bias growing at ``rate`` N/s along x from ``start`` to ``end`` s, gone after it."""
    return lambda t: np.array([rate * (t - start), 0.0, 0.0]) if start <= t < end else 0.0


def test_two_sound_readings_of_the_same_force_are_never_named():
    assert bias_reports(observations(1000)) == []


def test_a_push_that_both_readings_see_is_no_bias_nor_is_a_two_tick_gap():
    def push(t):  # a 20 N push for half a second
        return np.array([20.0, 0.0, 0.0]) if 4.0 <= t < 4.5 else 0.0

    assert bias_reports(observations(500, real=push)) == []

    def contact(t):  # 11 N in the wrist's reading only, for two ticks (its low-pass lags)
        return np.array([11.0, 0.0, 0.0]) if 4.0 <= t < 4.0 + 2 * TICK else 0.0

    assert bias_reports(observations(500, wrist=contact)) == []


def test_an_offset_between_the_readings_from_the_start_is_no_bias():
    assert bias_reports(observations(500, wrist=lambda t: np.array([2.0, -1.0, 1.5]))) == []


@pytest.mark.parametrize("rate", [0.5, 2.0])
def test_a_drifting_bias_is_named_a_tenth_of_a_second_after_it_reached_half_a_newton(rate):
    reports = bias_reports(observations(400, wrist=drift(rate, start=3.0)))
    first_t, amount = reports[0]
    # the bias is 0.5 N at `reached`; the median of the last 0.2 s is, 0.1 s later
    reached = 3.0 + LIMITS.bias_force / rate
    expected = reached + LIMITS.bias_time / 2
    # noise of 0.1 N per axis on both readings moves the crossing by a tick or two
    assert expected - 3 * TICK <= first_t <= expected + 3 * TICK
    assert amount >= LIMITS.bias_force


def test_a_bias_is_held_until_the_gap_falls_below_half_the_limit():
    reports = bias_reports(observations(400, wrist=drift(2.0, start=2.0, end=3.0)))
    times = [t for t, _ in reports]
    # named from 2.35 s (0.5 N at 2.25 s, then half the median's span) while the bias grows to
    # 2 N; once it is gone at 3 s, the median over 0.2 s drops within half of that span
    assert 2.3 <= times[0] <= 2.4
    assert 3.0 <= times[-1] <= 3.0 + LIMITS.bias_time / 2 + TICK
    assert np.allclose(np.diff(times), TICK)  # every tick between: no flicker


def test_without_the_arms_estimate_or_with_the_check_off_nothing_is_named():
    biased = drift(2.0, start=1.0)
    assert bias_reports(observations(300, wrist=biased, with_arm=False)) == []
    assert bias_reports(observations(300, wrist=biased), HealthLimits(bias_force=None)) == []


# --- the simulated arm's estimate ---------------------------------------------------------


def _settle(sim, seconds):
    for _ in range(round(seconds / sim.control_period)):
        sim.step()


def test_the_arms_estimate_reads_what_the_wrist_reads_at_rest_and_under_a_push():
    sim = make_sim()
    _settle(sim, 0.5)
    np.testing.assert_allclose(sim.arm_force(), sim.wrench()[:3], atol=0.05)  # free air: 0 N
    push = np.array([15.0, -10.0, 5.0])
    sim.disturbances = [ExternalForce(start=0.6, duration=5.0, force=tuple(push))]
    _settle(sim, 1.0)
    np.testing.assert_allclose(sim.arm_force(), push, atol=0.3)
    np.testing.assert_allclose(sim.arm_force(), sim.wrench()[:3], atol=0.3)
