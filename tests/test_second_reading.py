"""The GMR's force judged on two readings of it, the wrist's and the arm's joint-torque
estimate: a force only the wrist reads (a bias that drifts, or one already there when the skill
began) is no anomaly, a force both read is; off unless the monitor's bias check is on."""

import numpy as np
import pytest

from detectors import GMRExpert, GMRSpec, Monitor, Observation
from detectors.second_reading import ArmForceReading

SPEC = GMRSpec(
    inputs=("progress",),
    outputs={"force": ("force",), "change": ("force_change",), "weight": ("held_weight",)},
    n_components=3,
    noise={"progress": 0.01, "force": 0.05, "force_change": 0.05, "held_weight": 0.05},
)
T = 200  # ticks of a 4 s pour at 50 Hz
START = np.array([0.0, 0.0, -6.0])  # N, base frame: a 0.6 kg bottle held still


def true_force(i, weight=6.0, loss=2.0):
    """The force on the tool at tick ``i`` (N): a bottle of ``weight`` N loses ``loss`` N over
    the pour."""
    return np.array([0.0, 0.0, -weight + loss * i / (T - 1)])


def execution(rng, wrist_bias=None, real=None, weight=6.0, loss=2.0):
    """Per tick the features a pour's monitor gets: the wrist's force and those derived from it
    (skills/features.py), and the arm's estimate; ``wrist_bias(i)`` is read by the wrist
    alone, ``real(i)`` by both."""
    ref = None
    for i in range(T):
        true = true_force(i, weight, loss) + (0.0 if real is None else real(i))
        force = true + (0.0 if wrist_bias is None else wrist_bias(i)) + rng.normal(0, 0.02, 3)
        ref = force.copy() if ref is None else ref
        yield {
            "progress": np.array([i / (T - 1)]),
            "force": force,
            "force_change": force - ref,
            "held_weight": np.array([-ref[2]]),
            "arm_force": true + rng.normal(0, 0.02, 3),
        }


@pytest.fixture(scope="module")
def expert():
    rng = np.random.default_rng(0)
    groups = ("progress", *SPEC.output_groups)
    taught = [  # bottles of 5.6-6.4 N that lose 1.8-2.2 N
        {g: np.stack([f[g] for f in execution(rng, weight=w, loss=loss)]) for g in groups}
        for w, loss in zip(
            np.linspace(5.6, 6.4, 10), rng.permutation(np.linspace(1.8, 2.2, 10)), strict=True
        )
    ]
    return GMRExpert.fit({"pour": taught}, {"pour": SPEC}, alpha=2.0)


def judged(expert, stream, second):
    expert.second_force = ArmForceReading() if second else None
    expert.reset("pour")
    return [
        expert.step(Observation(t=i * 0.02, skill="pour", description="pour", progress=0.0,
                                features=f))
        for i, f in enumerate(stream)
    ]  # fmt: skip


def drift(rate_n_per_tick, from_tick):
    return lambda i: np.array([0.0, rate_n_per_tick * max(0, i - from_tick), 0.0])


def test_a_nominal_pour_is_normal_on_either_reading(expert):
    for second in (False, True):
        outs = judged(expert, execution(np.random.default_rng(1)), second)
        assert not any(o.anomaly for o in outs)


def test_a_drift_only_the_wrist_reads_is_no_anomaly_on_two_readings(expert):
    bias = drift(0.01, 50)  # 0.5 N/s sideways from 1 s: 1.5 N at the end
    alone = judged(expert, execution(np.random.default_rng(2), wrist_bias=bias), False)
    assert any(o.anomaly for o in alone)  # the wrist alone calls it a force anomaly
    both = judged(expert, execution(np.random.default_rng(2), wrist_bias=bias), True)
    assert not any(o.anomaly for o in both)
    # Both readings' distances are kept, the smaller one judged.
    last = both[-1].details
    assert last["force/D_M_arm"] < 1.0 < last["force/D_M_wrist"]
    assert last["force/D_M"] == last["force/D_M_arm"]


def test_a_bias_already_there_when_the_skill_began_is_not_in_the_arms_change_or_weight(expert):
    bias = lambda i: np.array([0.0, 0.0, -1.0]) if i < 100 else np.zeros(3)  # noqa: E731
    # A 1 N bias that goes at mid-pour: the wrist's reference and held weight keep it.
    alone = judged(expert, execution(np.random.default_rng(3), wrist_bias=bias), False)
    assert any(o.anomaly for o in alone)
    both = judged(expert, execution(np.random.default_rng(3), wrist_bias=bias), True)
    assert not any(o.anomaly for o in both)


def test_a_force_both_readings_see_is_an_anomaly_on_two_readings(expert):
    def push(i):  # 3 N against the bottle from 2 s
        return np.array([3.0, 0.0, 0.0]) if i >= 100 else np.zeros(3)

    outs = judged(expert, execution(np.random.default_rng(4), real=push), True)
    first = next(i for i, o in enumerate(outs) if o.anomaly)
    assert 100 <= first <= 101  # within one tick (20 ms) of the push
    assert not any(o.anomaly for o in outs[:100])


def test_the_arms_reading_of_the_derived_groups():
    reading = ArmForceReading()
    bias = np.array([0.5, 0.0, -1.0])  # N, in the wrist's reading since before the skill began
    ref = START + bias
    first = reading.groups({
        "force": START + bias, "force_change": np.zeros(3), "held_weight": np.array([-ref[2]]),
        "arm_force": START,
    })  # fmt: skip
    np.testing.assert_allclose(first["held_weight"], [6.0])  # the bottle's true weight, N
    later = reading.groups({
        "force": START + [0, 0, 2.0], "force_change": START + [0, 0, 2.0] - ref,
        "held_weight": np.array([-ref[2]]), "arm_force": START + [0, 0, 2.0],
    })  # fmt: skip
    # The bias went: the wrist's change reads 2 N + 1 N - 0.5 N sideways, the arm's 2 N lost.
    np.testing.assert_allclose(later["force_change"], [0.0, 0.0, 2.0])
    assert reading.groups({"force": START}) is None  # no arm estimate on this tick
    reading.reset()
    again = reading.groups({"force": START, "arm_force": START + [0, 0, 1.0]})
    np.testing.assert_allclose(again["force"], START + [0, 0, 1.0])


def test_the_monitor_reads_the_force_twice_only_while_its_bias_check_is_on(expert):
    monitor = Monitor({"gmr": expert})
    assert expert.second_force is None
    monitor.set_bias_check(0.5)
    assert isinstance(expert.second_force, ArmForceReading)
    monitor.set_bias_check(None)
    assert expert.second_force is None
