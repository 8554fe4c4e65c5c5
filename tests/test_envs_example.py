"""examples/gym_policy.py: a user's policy that misplaces the glass, caught by the monitor."""

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _example():
    spec = importlib.util.spec_from_file_location("gym_policy", REPO / "examples/gym_policy.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.needs_models
def test_the_overshooting_pour_is_stopped_before_a_drop_is_spilled():
    result = _example().run(offset=0.08, policy="retreat")
    assert result["status"] == "halted" and result["first_alarm"] is not None
    assert result["spilled_ml"] == 0.0  # ml


@pytest.mark.slow
@pytest.mark.needs_models
def test_watched_only_the_same_pour_spills_and_the_correct_one_is_not_stopped():
    example = _example()
    watched = example.run(offset=0.08, policy="none")
    assert watched["first_alarm"] is not None and watched["spilled_ml"] > 100.0  # ml
    correct = example.run(offset=0.0, policy="retreat")
    assert correct["first_alarm"] is None and correct["success"]
