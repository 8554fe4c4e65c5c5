"""The held-out variation scenarios (scenarios/heldout/): each loads with its task, changes one
thing against the scenario it extends, has a seed of its own, and training never reads it.
No simulation: files and dataclasses only."""

from dataclasses import fields, is_dataclass, replace
from pathlib import Path

import pytest
import yaml

from demo.config.scenario import load_scenario_and_task
from demo.config.task import load_task
from demo.training.plan import task_scenarios, vlm_data_scenarios
from detectors.vlm_model import WordTokenizer

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"
HELDOUT = SCENARIOS / "heldout"

# file under scenarios/heldout -> (the scenario it extends, under scenarios/; the fields it
# changes, by dotted path). Beside them a file may set only its name, seed and expect.
VARIATIONS = {
    "pouring/glass_far.yaml": ("pouring/nominal.yaml", {"randomisation.object_offset"}),
    "pouring/camera_moved.yaml": ("pouring/nominal.yaml", {"camera.eye", "camera.target"}),
    "pouring/half_full.yaml": ("pouring/nominal.yaml", {"randomisation.fill_level"}),
    "pouring/paraphrased.yaml": ("pouring/nominal.yaml", {"descriptions"}),
    "pouring/lighting.yaml": (
        "pouring/nominal.yaml",
        {"randomisation.colour_jitter", "randomisation.light_jitter"},
    ),
    "pouring/overshoot_subtle.yaml": ("pouring/overshoot.yaml", {"anomaly.distance"}),
    "box_grasping/box_offset.yaml": ("box_grasping/nominal.yaml", {"randomisation.object_offset"}),
    "box_grasping/box_turned.yaml": (
        "box_grasping/nominal.yaml",
        {"randomisation.object_yaw_offset_deg"},
    ),
    "box_grasping/camera_moved.yaml": (
        "box_grasping/nominal.yaml",
        {"camera.eye", "camera.target"},
    ),
    "box_grasping/paraphrased.yaml": ("box_grasping/nominal.yaml", {"descriptions"}),
    "box_grasping/box_missed_far.yaml": (
        "box_grasping/box_missed.yaml",
        {"randomisation.object_offset"},
    ),
}
BOOKKEEPING = {"name", "seed", "expect"}
HELDOUT_FALSE_ALARM_RATE = 0.05  # the nominal variations' goal (docs/scenarios.md)


def _leaves(value, prefix=""):
    """A dataclass as {dotted path: value}; mappings, lists and other values are leaves."""
    if not is_dataclass(value):
        return {prefix: value}
    out = {}
    for f in fields(value):
        out.update(_leaves(getattr(value, f.name), f"{prefix}.{f.name}" if prefix else f.name))
    return out


def _changed(scenario, base):
    a, b = _leaves(scenario), _leaves(base)
    assert a.keys() == b.keys()  # the same anomaly type, or both nominal
    return {k for k in a if a[k] != b[k] and k.split(".")[0] not in BOOKKEEPING}


def test_the_table_names_every_held_out_file():
    found = {p.relative_to(HELDOUT).as_posix() for p in HELDOUT.glob("*/*.yaml")}
    assert found == set(VARIATIONS)
    assert not list(HELDOUT.glob("*.yaml")) and not list(HELDOUT.glob("*/*/*.yaml"))


@pytest.mark.parametrize("name", sorted(VARIATIONS))
def test_a_held_out_file_changes_one_thing_against_the_file_it_extends(name):
    path = HELDOUT / name
    base_name, intended = VARIATIONS[name]
    base_path = SCENARIOS / base_name
    raw = yaml.safe_load(path.read_text())
    assert (path.parent / raw["extends"]).resolve() == base_path.resolve()
    assert path.read_text().startswith("# Held out from training")

    scenario, task = load_scenario_and_task(path)
    base, base_task = load_scenario_and_task(base_path)
    assert task is not None and task.name == base_task.name == path.parent.name
    assert scenario.name == f"heldout_{task.name}_{path.stem}"
    assert _changed(scenario, base) == intended

    if scenario.descriptions:  # the task differs in its skills' wording only
        assert [replace(s, description="") for s in task.skills] == [
            replace(s, description="") for s in base_task.skills
        ]
    else:
        assert task == base_task

    if scenario.anomaly is None:
        assert scenario.expect.false_alarm_rate == HELDOUT_FALSE_ALARM_RATE
        assert scenario.expect.task_success_rate == base.expect.task_success_rate
    else:  # an anomaly variation keeps its base's goals
        assert scenario.anomaly_type == base.anomaly_type
        assert scenario.expect == base.expect


@pytest.mark.parametrize("name", [n for n in sorted(VARIATIONS) if n.endswith("paraphrased.yaml")])
def test_a_paraphrase_rewords_every_skill_with_no_word_training_labels_with(name):
    """None of the task file's descriptions' words, nor of its training paraphrases'."""
    scenario, task = load_scenario_and_task(HELDOUT / name)
    _, base_task = load_scenario_and_task(SCENARIOS / VARIATIONS[name][0])
    assert set(scenario.descriptions) == {s.id for s in base_task.skills}
    paraphrases = base_task.training.vlm.paraphrases
    texts = [t for s in base_task.skills for t in (s.description, *paraphrases.get(s.id, ()))]
    task_words = {w for text in texts for w in WordTokenizer.words(text)}
    for skill in task.skills:
        words = set(WordTokenizer.words(skill.description))
        assert words and not words & task_words, skill.id


def test_every_held_out_seed_is_its_own():
    seeds = {}
    for path in sorted(SCENARIOS.rglob("*.yaml")):
        if path.parent.name != "tasks":
            seed = load_scenario_and_task(path)[0].seed
            seeds.setdefault(seed, []).append(path.relative_to(SCENARIOS).as_posix())
    for name in VARIATIONS:
        seed = load_scenario_and_task(HELDOUT / name)[0].seed
        assert seeds[seed] == [f"heldout/{name}"], f"seed {seed}: {seeds[seed]}"


@pytest.mark.parametrize("task", ["pouring", "box_grasping"])
def test_training_never_reads_a_held_out_file(task):
    trained = {p.resolve() for p in task_scenarios(task)}
    assert trained  # the task's own scenarios are there
    # the VLM's data: the same files, with the task file's training.vlm.variety and scenes
    assert {p.resolve() for _, p, _ in vlm_data_scenarios(load_task(task))} == trained
    assert not trained & {(HELDOUT / n).resolve() for n in VARIATIONS}
    assert all(HELDOUT not in p.parents for p in trained)
