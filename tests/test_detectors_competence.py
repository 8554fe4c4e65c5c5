"""Competence apart from anomaly: a bottle of a weight never taught is unfamiliar, an empty one
(a taught anomaly's context) stays an anomaly, and the execution going wrong later is one."""

import numpy as np
import pytest

from detectors import GMRExpert, GMRSpec, Monitor, Observation
from detectors.competence import (
    AnomalousContext,
    TaughtContexts,
    Unfamiliarity,
    beyond_threshold,
)
from detectors.taught import TaughtData, load_taught, refit_with_taught, save_taught

SPEC = GMRSpec(
    inputs=("progress",),
    outputs={"distance": ("pos",), "weight": ("held_weight",)},
    n_components=3,
    noise={"progress": 0.01, "pos": 0.002, "held_weight": 0.1},
)
T = 100


def _execution(rng, weight):
    """A pour's features: the TCP height (m) along the skill, the held weight (N) constant."""
    s = np.linspace(0, 1, T)[:, None]
    pos = 0.3 - 0.1 * s + rng.normal(0, 0.001, (T, 1))
    return {"progress": s, "pos": pos, "held_weight": np.full((T, 1), weight)}


def _taught(seed=0):
    rng = np.random.default_rng(seed)
    return {"pour": [_execution(rng, w) for w in np.linspace(3.0, 4.5, 8)]}


def _expert(contexts=None):
    contexts = contexts or TaughtContexts({"pour": ("weight",)})
    base = GMRExpert.fit(_taught(), {"pour": SPEC}, alpha=2.0)
    return GMRExpert(base.models, alpha=2.0, contexts=contexts, units={"held_weight": "N"})


def _obs(i, weight, pos_offset=0.0):
    s = i / (T - 1)
    feats = {
        "progress": np.array([s]),
        "pos": np.array([0.3 - 0.1 * s + pos_offset]),
        "held_weight": np.array([weight]),
    }
    return Observation(t=0.02 * i, skill="pour", description="pour", progress=s, features=feats)


def _run(expert, weight, pos_offset_from=None, ticks=40):
    expert.reset("pour")
    outs = []
    for i in range(ticks):
        off = 0.05 if pos_offset_from is not None and i >= pos_offset_from else 0.0
        outs.append(expert.step(_obs(i, weight, off)))
    return outs


def test_a_bottle_heavier_than_any_taught_is_unfamiliar_with_its_excess_in_newtons():
    outs = _run(_expert(), weight=6.0)
    first = outs[0]
    assert not first.anomaly  # withheld from the vote: not an anomaly
    (part,) = first.unfamiliar
    assert part.expert == "gmr" and part.part.startswith("weight") and part.unit == "N"
    assert part.withheld
    # 6.0 N against bottles of 3.0-4.5 N: beyond the threshold by a good part of the 1.5 N.
    assert 0.3 < part.amount < 3.0
    assert all(o.unfamiliar == first.unfamiliar for o in outs)  # held for the execution


def test_a_familiar_bottle_is_judged_as_always():
    outs = _run(_expert(), weight=3.8)
    assert not any(o.unfamiliar for o in outs)
    assert not any(o.anomaly for o in outs)


def test_the_execution_going_wrong_later_is_an_anomaly_even_with_an_unfamiliar_bottle():
    outs = _run(_expert(), weight=6.0, pos_offset_from=20)
    assert not any(o.anomaly for o in outs[:20])
    assert all(o.anomaly for o in outs[21:])  # 5 cm off the course: the distance's alarm
    assert all(o.unfamiliar for o in outs)


def test_a_taught_anomalys_context_stays_an_anomaly():
    empty = AnomalousContext("empty_bottle", {"held_weight": np.array([[1.9], [2.0], [2.1]])})
    contexts = TaughtContexts({"pour": ("weight",)}, {"pour": (empty,)})
    outs = _run(_expert(contexts), weight=2.05)
    assert outs[0].anomaly and not outs[0].unfamiliar
    # A bottle lighter than taught but far from empty is new, not the empty bottle.
    outs = _run(_expert(contexts), weight=2.7)
    assert outs[0].unfamiliar and not outs[0].anomaly


def test_without_taught_contexts_the_expert_is_the_papers():
    base = GMRExpert.fit(_taught(), {"pour": SPEC}, alpha=2.0)
    outs = _run(base, weight=6.0)
    assert outs[0].anomaly and not outs[0].unfamiliar


def test_a_later_skills_start_is_not_context_unless_named():
    # Only the weight is context: a start off the course is the previous skill gone wrong.
    outs = _run(_expert(), weight=3.8, pos_offset_from=0)
    assert outs[0].anomaly and not outs[0].unfamiliar


def test_the_monitor_confirms_an_unfamiliar_setup_through_its_filter():
    monitor = Monitor({"gmr": _expert()}, window=8)
    monitor.reset("pour")
    states = [monitor.step(_obs(i, 6.0)).state for i in range(8)]
    assert states[:4] == ["normal"] * 4  # 5 of 8 ticks, as an alarm needs
    assert states[4:] == ["unfamiliar"] * 4
    decision = monitor.step(_obs(8, 6.0))
    assert decision.unfamiliar and not decision.anomaly
    assert decision.unfamiliarities[0].describe().startswith("gmr weight (held_weight) +")


def test_the_excess_beyond_the_threshold_is_measured_along_the_ray():
    assert beyond_threshold(np.array([5.0]), np.array([3.0]), epsilon=2.0) == pytest.approx(1.0)
    assert beyond_threshold(np.array([1.0]), np.array([3.0]), epsilon=2.0) == pytest.approx(-1.0)
    amount = beyond_threshold(np.array([3.0, 4.0]), np.zeros(2), epsilon=5.0)
    assert amount == pytest.approx(4.0)  # 5 m off, the threshold at 1 m along the ray


def test_an_unfamiliarity_describes_itself_in_its_unit():
    part = Unfamiliarity("vlm", "scene", 3.4, "x p99", False)
    assert part.describe() == "vlm scene at 3.40 x its training p99"


def test_taught_data_round_trip_and_refit_with_added_runs(tmp_path):
    empty = AnomalousContext("empty_bottle", {"held_weight": np.array([[2.0], [2.1]])})
    data = TaughtData(_taught(), TaughtContexts({"pour": ("weight",)}, {"pour": (empty,)}))
    save_taught(data, tmp_path / "taught.npz")
    back = load_taught(tmp_path / "taught.npz")
    assert back.contexts.modalities == {"pour": ("weight",)}
    np.testing.assert_array_equal(
        back.contexts.contexts["pour"][0].samples["held_weight"], [[2.0], [2.1]]
    )
    for a, b in zip(back.executions["pour"], data.executions["pour"], strict=True):
        np.testing.assert_array_equal(a["held_weight"], b["held_weight"])
    only_contexts = load_taught(tmp_path / "taught.npz", executions=False)
    assert only_contexts.executions == {} and len(only_contexts.contexts) == 1

    expert = _expert(back.contexts)
    assert _run(expert, weight=6.0)[0].unfamiliar
    rng = np.random.default_rng(5)
    added = {"pour": [_execution(rng, w) for w in (5.8, 6.0, 6.2)]}
    adapted = refit_with_taught(expert, back, added, seed=0)
    outs = _run(adapted, weight=6.1)
    assert not any(o.unfamiliar or o.anomaly for o in outs)  # the heavy bottle is taught now
    assert _run(adapted, weight=3.5)[0].unfamiliar == ()  # and the old ones still are


def test_refit_refuses_taught_data_without_the_skill():
    with pytest.raises(ValueError, match="no executions of skills"):
        refit_with_taught(_expert(), TaughtData(), {"pour": []}, seed=0)
