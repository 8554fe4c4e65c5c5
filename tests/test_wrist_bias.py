"""The wrist checked against the arm's own estimate of the same force: a bias that drifts is
named, a force that both readings see is not; the simulated arm's joint-torque estimate."""

import numpy as np
import pytest

from demo.bench.controller_checks import make_sim
from detectors import ExpertOutput, Monitor, Observation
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


def test_one_reading_off_right_after_the_reference_second_is_no_bias():
    # the reference is the median of the first second of ticks (from 0.02 s, the first with a
    # tick before it); the first tick judged after it, at 1.06 s, is no median on its own
    def one_off(t):
        return np.array([0.0, 0.0, 0.8]) if 1.05 < t < 1.07 else 0.0

    assert bias_reports(observations(200, wrist=one_off)) == []


def test_an_offset_between_the_readings_from_the_start_is_no_bias():
    assert bias_reports(observations(500, wrist=lambda t: np.array([2.0, -1.0, 1.5]))) == []


@pytest.mark.parametrize("rate", [0.5, 2.0])
def test_a_drifting_bias_is_named_a_tenth_of_a_second_after_it_reached_the_limit(rate):
    reports = bias_reports(observations(400, wrist=drift(rate, start=3.0)))
    first_t, amount = reports[0]
    # the bias reaches the limit (0.5 N + 2 % of the 3 N weight) at `reached`; the median of
    # the last 0.2 s does 0.1 s later
    reached = 3.0 + (LIMITS.bias_force + LIMITS.bias_share * 3.0) / rate
    expected = reached + LIMITS.bias_time / 2
    # noise of 0.1 N per axis on both readings moves the crossing by a tick or two
    assert expected - 3 * TICK <= first_t <= expected + 3 * TICK
    assert amount >= LIMITS.bias_force


def test_a_bias_is_held_until_the_gap_falls_below_half_the_limit():
    reports = bias_reports(observations(400, wrist=drift(2.0, start=2.0, end=3.0)))
    times = [t for t, _ in reports]
    # named from 2.38 s (0.56 N at 2.28 s, then half the median's span) while the bias grows
    # to 2 N; once it is gone at 3 s, the median over 0.2 s drops within half of that span
    assert 2.32 <= times[0] <= 2.44
    assert 3.0 <= times[-1] <= 3.0 + LIMITS.bias_time / 2 + TICK
    assert np.allclose(np.diff(times), TICK)  # every tick between: no flicker


def test_readings_that_agree_to_one_percent_of_a_large_force_are_no_bias():
    def press(t):  # pressing 60 N down from 2 s on, the wrist reading 1 % more
        return np.array([0.0, 0.0, 60.0]) if t >= 2.0 else 0.0

    def one_percent(t):
        return np.array([0.0, 0.0, 0.6]) if t >= 2.0 else 0.0

    assert bias_reports(observations(500, real=press, wrist=one_percent)) == []
    drifting = drift(2.0, start=6.0)
    assert bias_reports(observations(500, real=press, wrist=lambda t: one_percent(t) + drifting(t)))


def test_without_the_arms_estimate_or_a_limit_nothing_is_named():
    biased = drift(2.0, start=1.5)
    assert bias_reports(observations(300, wrist=biased, with_arm=False)) == []
    assert bias_reports(observations(300, wrist=biased), HealthLimits()) == []  # off by default


def test_a_monitor_given_a_limit_names_the_wrist_and_its_gmr_abstains():
    class Constant:  # an expert fed by `sensors` that always answers the same
        def __init__(self, name, sensors, anomaly):
            self.name, self.sensors, self.out = name, sensors, ExpertOutput(anomaly, 0.9)

        def reset(self, skill):
            pass

        def step(self, obs):
            return self.out

    gmr = Constant("gmr", ("wrist",), anomaly=True)  # what a bias judged as a force looks like
    monitor = Monitor({"gmr": gmr, "vlm": Constant("vlm", ("camera",), False)}, window=1)
    monitor.set_bias_check(0.5)
    monitor.reset("pour")
    decisions = [monitor.step(obs) for obs in observations(300, wrist=drift(2.0, start=3.0))]
    named = [d for d in decisions if d.sensor_faults]
    assert named and all(d.sensor_faults[0].reason == "off the arm's estimate" for d in named)
    assert all(d.experts["gmr"].confidence == 0.0 and not d.anomaly for d in named)
    with pytest.raises(ValueError, match="newtons"):
        monitor.set_bias_check(-1.0)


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
