"""Held-out variations a scenario file can state alone: a fixed object offset, a push from
above, a user's own skill descriptions; and `moe-demo check` on a task file."""

import numpy as np
import pytest

from demo.cli.main import main
from demo.config.loader import ConfigError
from demo.config.scenario import load_scenario_and_task
from demo.run.rollout import build_world, episode_rng, load_inputs
from robots.pouring.anomalies import Perturbation
from robots.pouring.config import PerturbationConfig


def _scenario(tmp_path, *lines):
    path = tmp_path / "variation.yaml"
    path.write_text("\n".join([f"extends: {NOMINAL}", *lines]) + "\n")
    return path


NOMINAL = (
    __import__("pathlib").Path(__file__).resolve().parents[1] / "scenarios/pouring/nominal.yaml"
)


def test_a_fixed_offset_moves_the_glass_by_exactly_that(tmp_path):
    path = _scenario(
        tmp_path, "randomisation:\n  object_position: 0.0\n  object_offset: [0.05, -0.02]\n"
    )
    inputs = load_inputs(path, need_models=False)
    world = build_world(inputs.scenario, inputs.task, episode_rng(inputs.scenario, 0))
    try:
        home = np.asarray(inputs.task.world.glass_position)
        np.testing.assert_allclose(world.glass_home[:2], home + (0.05, -0.02), atol=1e-12)  # m
    finally:
        world.close()


def test_a_push_from_above_points_down_with_its_full_force():
    config = PerturbationConfig(force=50.0, direction_deg=30.0, elevation_deg=-90.0)
    (push,) = Perturbation(config, np.random.default_rng(0)).pushes
    down = push.force * np.sin(push.elevation)
    assert down == pytest.approx(-50.0) and push.force * np.cos(push.elevation) < 1e-12  # N


def test_a_scenario_gives_the_monitor_its_own_wording_and_refuses_an_unknown_skill(tmp_path):
    path = _scenario(
        tmp_path, "descriptions:\n  pour: tip the bottle so the juice runs into the cup\n"
    )
    _, task = load_scenario_and_task(path)
    texts = {s.id: s.description for s in task.skills}
    assert texts["pour"] == "tip the bottle so the juice runs into the cup"
    assert texts["approach"] == "bring the bottle above the glass, upright"  # the task file's
    bad = _scenario(tmp_path, "descriptions:", "  pur: typo")
    with pytest.raises(ConfigError, match="descriptions.pur: unknown skill"):
        load_scenario_and_task(bad)


def test_check_validates_a_task_file_as_a_task(capsys):
    task = NOMINAL.parents[1] / "tasks/pouring.yaml"
    assert main(["check", str(task)]) == 0
    assert "ok (task pouring, skills approach, pour)" in capsys.readouterr().out
