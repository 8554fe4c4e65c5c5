"""Tests marked ``needs_models`` run the shipped models; without them they are skipped."""

from pathlib import Path

import pytest

MODELS = Path(__file__).resolve().parents[1] / "models"


@pytest.fixture(scope="module")
def pouring():
    """The pouring world of the nominal scenario, episode 0 (no monitor, nothing recorded)."""
    from demo.run.rollout import Harness, build_rollout, load_inputs

    inputs = load_inputs("scenarios/pouring/nominal.yaml")
    with build_rollout(
        inputs.scenario,
        inputs.task,
        inputs.models,
        0,
        policy="none",
        harness=Harness(monitor=False, record=False),
    ) as rollout:
        yield rollout.world


def pytest_collection_modifyitems(config, items):
    missing = [t for t in ("pouring", "box_grasping") if not (MODELS / t / "vlm.pt").exists()]
    if not missing:
        return
    skip = pytest.mark.skip(reason=f"no trained models for {', '.join(missing)} (moe-demo train)")
    for item in items:
        if "needs_models" in item.keywords:
            item.add_marker(skip)
