"""The box-grasping world's VLM training labels (``BoxGraspingWorld.vlm_label``) over episodes.

The episodes are the world tests' (``test_box_grasping_world.runs``: the scripted reference
motion, a label every monitor tick), shared with them when both modules run; two seeds here.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_box_grasping_world import SEEDS, _warm, runs

from demo.config.task import load_task

LABEL_SEEDS = SEEDS[:2]
CONDITIONS = ["nominal", "box_missed", "slides_locked", "push_free_space", "pull_tensioning"]
SKILL_IDS = ["approach", "push_down", "move_closer", "rotate"]


@pytest.fixture(scope="module", autouse=True)
def _label_runs():
    _warm(CONDITIONS, LABEL_SEEDS)


def _collapse(labels: np.ndarray) -> list[str]:
    """The label sequence without repeats, e.g. ``["pre", "effect"]``."""
    return [str(a) for i, a in enumerate(labels) if i == 0 or a != labels[i - 1]]


def test_nominal_goes_from_pre_to_effect_in_every_skill_within_the_expected_states():
    task = load_task("box_grasping")
    for r in runs("nominal", LABEL_SEEDS):
        for skill in task.skills:
            mask = r["skill"] == skill.id
            assert _collapse(r["label"][mask]) == ["pre", "effect"], (skill.id, r["label"][mask])
            # The labels are a possible g(progress) at every tick (the YAML's table fits them).
            g = skill.expected_state_table()
            for progress, label in zip(r["progress"][mask], r["label"][mask], strict=True):
                assert label in g(progress), (skill.id, progress, label)


def test_box_missed_reads_unsatisfied_from_push_down_on():
    for r in runs("box_missed", LABEL_SEEDS):
        labels, skill = r["label"], r["skill"]
        unsatisfied = labels == "unsatisfied"
        assert not unsatisfied[skill == "approach"].any()
        onset = int(np.argmax(unsatisfied))
        assert unsatisfied.any() and skill[onset] == "push_down"
        assert unsatisfied[onset:].all()  # and stays so: the gripper never meets the wall
        assert "effect" not in set(labels[skill == "push_down"])


def test_locked_slides_never_reach_the_push_down_effect():
    for r in runs("slides_locked", LABEL_SEEDS):
        labels = r["label"][r["skill"] == "push_down"]
        assert set(labels) == {"pre"}, labels  # nothing moves: effect not reached
        assert max(r["slide_left"].max(), r["slide_right"].max()) < 0.005  # m, locked


@pytest.mark.parametrize("condition", ["push_free_space", "pull_tensioning"])
def test_a_persons_push_reads_unsatisfied_while_it_acts(condition):
    for r in runs(condition, LABEL_SEEDS):
        acting = r["applied_force"] >= 5.0  # N
        unsatisfied = r["label"] == "unsatisfied"
        assert acting.any() and unsatisfied[acting].all()
        start = int(np.argmax(acting))
        assert not unsatisfied[:start].any()  # nothing was wrong before the push
