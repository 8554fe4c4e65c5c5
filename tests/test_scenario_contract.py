"""The contract every scenario file under scenarios/ keeps (in the manner of dm_control's
suite-wide tests): it loads, builds its world, runs half a second closed loop with its own
monitor and supervisor, and reports ground truth, harm and the log's fields as documented."""

from pathlib import Path

import numpy as np
import pytest

from demo.config.scenario import load_scenario
from demo.run.episode import filtered_predictions
from demo.run.rollout import Harness, build_rollout, load_inputs
from robots.registry import world_type

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = sorted(p for p in (REPO / "scenarios").rglob("*.yaml") if p.parent.name != "tasks")
RUNNABLE = [p for p in SCENARIOS if load_scenario(p).task]
SECONDS = 0.5


def test_every_scenario_file_loads_and_is_covered():
    assert len(SCENARIOS) >= 14 and len(RUNNABLE) == len(SCENARIOS) - 1  # panda_hold: no task
    for path in SCENARIOS:
        scenario = load_scenario(path)
        assert scenario.name and scenario.episodes >= 1


@pytest.mark.parametrize(
    "path",
    RUNNABLE,
    ids=lambda p: p.stem if p.parent.name == "scenarios" else f"{p.parent.name}/{p.stem}",
)
def test_a_scenario_runs_half_a_second_closed_loop_with_its_documented_fields(path):
    inputs = load_inputs(path)
    scenario, task = inputs.scenario, inputs.task
    if scenario.anomaly is not None:  # the anomaly belongs to the task's world
        assert scenario.anomaly_type in world_type(task.world.type).anomalies
    with build_rollout(
        scenario, task, inputs.models, 0, harness=Harness(time_limit=SECONDS)
    ) as rollout:
        outcome = rollout.run()
        world = rollout.world
        assert outcome.status == "timeout" and world.time == pytest.approx(SECONDS)
        assert isinstance(world.ground_truth(), bool)
        harm, figures = world.harm(), world.harm_figures()
        assert figures, "a world declares at least one harm figure"
        for figure in figures:
            assert np.isfinite(harm[figure.name]) and figure.unit and figure.limit >= 0.0
        assert isinstance(world.harmed(), bool) and isinstance(world.success(), bool)
        log = rollout.recorder.arrays()
    ticks = round(SECONDS * scenario.rates.monitor_hz)
    assert len(log["t"]) == ticks
    np.testing.assert_allclose(np.diff(log["t"]), scenario.rates.monitor_period, atol=1e-9)
    for key in ("skill", "progress", "phase", "ground_truth", "moe/anomaly", "moe/confidence"):
        assert key in log and np.isfinite(log[key]).all(), key
    assert ((log["progress"] >= 0.0) & (log["progress"] <= 1.0)).all()
    for expert in scenario.monitor.experts:
        assert f"{expert}/anomaly" in log
    assert any(k.startswith("world/") for k in log) and any(k.startswith("feature/") for k in log)
    preds = filtered_predictions(log, scenario.monitor.window)
    assert set(preds) == {"moe", *scenario.monitor.experts}
    assert all(p.shape == (ticks,) for p in preds.values())


def test_building_a_monitor_sets_the_vlm_inference_threads():
    import torch

    from demo.run.rollout import build_monitor

    inputs = load_inputs(REPO / "scenarios/pouring/nominal.yaml")
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        monitor = build_monitor(inputs.scenario.monitor, inputs.task, inputs.models)
        assert "vlm" in monitor.experts
        assert torch.get_num_threads() == inputs.scenario.monitor.inference_threads == 1
    finally:
        torch.set_num_threads(before)
