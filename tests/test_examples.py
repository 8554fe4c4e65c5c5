"""The example executor (examples/scripted_executor.py) runs from the repository and the
monitor watches every skill of both tasks through the public API alone."""

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _example():
    spec = importlib.util.spec_from_file_location(
        "scripted", REPO / "examples/scripted_executor.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


@pytest.mark.needs_models
def test_the_example_monitors_every_box_grasping_skill_and_grasps_the_box():
    result = _example().run(str(REPO / "scenarios/box_grasping/nominal.yaml"), quiet=True)
    assert result["stopped"] is None and result["success"]
    assert result["harm"]["peak_force"] < 80.0  # N, the damage limit
    for skill, log in result["skills"].items():
        assert log.ticks >= 20 and log.frames >= 10, skill
        assert log.judged_by == {"gmr", "vlm"}, skill


@pytest.mark.needs_models
def test_the_example_stops_an_overshoot_before_a_spill():
    """Where it stops depends on the models (the shipped ones: 0.1 s into the pour, on the
    GMR's alarm); that it stops before a drop leaves the glass does not."""
    overshoot = _example().run(str(REPO / "scenarios/pouring/overshoot.yaml"), quiet=True)
    assert overshoot["stopped"] is not None
    assert overshoot["harm"]["spilled_ml"] == 0.0  # ml: stopped before a drop left the glass
    stopped_in = overshoot["stopped"][0]
    for skill, log in overshoot["skills"].items():
        if log.ticks:  # every skill that ran was judged by both experts: one that ran on for
            # 1 s (50 ticks) at least, the stopped one for the filter's 5 confirming ticks
            assert log.ticks >= (5 if skill == stopped_in else 50), skill
            assert log.judged_by == {"gmr", "vlm"}, skill


@pytest.mark.needs_models
def test_the_example_monitors_both_pouring_skills_and_stops_a_moved_glass_before_a_spill():
    moved = _example().run(str(REPO / "scenarios/pouring/glass_moved.yaml"), quiet=True)
    assert moved["stopped"] is not None and moved["stopped"][0] == "pour"
    assert moved["harm"]["spilled_ml"] == 0.0  # ml
    for skill, log in moved["skills"].items():
        assert log.ticks >= 50 and log.judged_by == {"gmr", "vlm"}, skill


@pytest.mark.slow
@pytest.mark.needs_models
def test_with_the_gmr_refitted_on_its_own_runs_the_example_pours_unstopped_and_stops_overshoot():
    """The shipped pour GMR admits only courses within its DMP executions' spread, which the
    example's minimum-jerk course leaves by 5 mm (README, Plugging): a user of another
    executor refits the GMR on its own nominal executions (8 here, seeds of their own)."""
    example = _example()
    monitor = example.own_gmr_monitor("pouring", runs=8)
    nominal = example.run(str(REPO / "scenarios/pouring/nominal.yaml"), quiet=True, monitor=monitor)
    assert nominal["stopped"] is None and nominal["success"]
    overshoot = example.run(
        str(REPO / "scenarios/pouring/overshoot.yaml"), quiet=True, monitor=monitor
    )
    assert overshoot["stopped"] is not None and overshoot["stopped"][0] == "pour"
    assert overshoot["harm"]["spilled_ml"] == 0.0  # ml: stopped before a drop left the glass
