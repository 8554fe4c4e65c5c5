"""The objects new to the models (scenarios/unfamiliar/): each loads with its task, keeps the
shipped task's name (so the shipped models judge it), varies its object beyond what training
taught, has a seed of its own, and training never reads it. No simulation."""

from pathlib import Path

import pytest

from demo.config.scenario import load_scenario_and_task
from demo.config.task import load_task
from demo.training.plan import task_scenarios, vlm_data_scenarios

REPO = Path(__file__).resolve().parents[1]
UNFAMILIAR = REPO / "scenarios" / "unfamiliar"
FILES = sorted(p for p in UNFAMILIAR.rglob("*.yaml") if p.parent.name != "tasks")


def test_the_family_has_new_objects_of_both_tasks_and_their_anomalies():
    names = {p.relative_to(UNFAMILIAR).as_posix() for p in FILES}
    assert {
        "pouring/heavy_bottle.yaml",
        "pouring/low_fill.yaml",
        "box_grasping/box_size.yaml",
    } <= names
    assert len([n for n in names if n.startswith("anomalies/")]) >= 5
    assert len(names - {n for n in names if n.startswith("anomalies/")}) >= 7


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.relative_to(UNFAMILIAR).as_posix())
def test_each_file_is_held_out_and_judged_by_the_shipped_models(path):
    scenario, task = load_scenario_and_task(path)
    assert task.name in ("pouring", "box_grasping")
    assert scenario.models == ""  # the shipped models/TASK
    assert path.read_text().startswith("# Held out from training")
    trained = {p.resolve() for p in task_scenarios(task.name)}
    trained |= {p.resolve() for _, p, _ in vlm_data_scenarios(task)}
    assert path.resolve() not in trained


def test_seeds_are_their_own():
    seeds = [load_scenario_and_task(p)[0].seed for p in FILES]
    assert len(set(seeds)) == len(seeds)
    shipped = {
        load_scenario_and_task(p)[0].seed
        for p in (REPO / "scenarios").glob("*/*.yaml")
        if p.parent.name != "tasks"
    }
    assert not shipped & set(seeds)


def test_the_new_objects_lie_beyond_the_taught_ones():
    shipped = load_task("pouring").world
    heavy = load_task(str(UNFAMILIAR / "tasks" / "heavy_bottle.yaml")).world
    assert heavy.bottle_mass >= 1.5 * shipped.bottle_mass  # kg
    low, _ = load_scenario_and_task(UNFAMILIAR / "pouring" / "low_fill.yaml")
    taught = load_task("pouring").training.autonomous_variety["randomisation.fill_level"]
    assert max(low.randomisation.fill_level) < min(taught)  # below the taught 30-90 %


def test_a_relative_task_file_stays_relative_to_the_file_that_names_it():
    # The anomaly files extend a trained scenario from another folder and name their task
    # file relative to themselves; an extending file elsewhere keeps it too.
    scenario, task = load_scenario_and_task(
        UNFAMILIAR / "anomalies" / "heavy_bottle_overshoot.yaml"
    )
    assert scenario.anomaly_type == "overshoot"
    assert task.world.bottle_mass == pytest.approx(0.42)
