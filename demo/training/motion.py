"""Training's stages 1 and 2: the skills' DMPs and the GMR expert, from successful executions.

1. Kinesthetic demonstrations (the paper's counts, the task file's ``training`` section): the
   scripted reference motion performed with human-like variability in the nominal world.
   DMPs per skill are learned from them; their monitor features train the GMR expert.
2. Autonomous runs (box grasping: 3): the learned DMPs executed nominally, their features
   added to the GMR's data (the paper's 3 kinesthetic + 3 autonomous).

The GMR's alpha is the scenario's (or :data:`~demo.training.calibrate.DEFAULT_ALPHA`) until
the VLM's held-out episodes calibrate it (:mod:`demo.training.calibrate`).
"""

from __future__ import annotations

from dataclasses import dataclass

from demo.config.scenario import Scenario
from demo.config.task import TaskDefinition
from demo.training.calibrate import DEFAULT_ALPHA
from demo.training.collect import collect_autonomous, collect_demonstrations
from detectors import GMRExpert
from skills.dmp import CartesianDMP

DMP_SUBSTEP = 0.005  # s: 0.2 mm RMS against 1 ms substeps, at half the cost


@dataclass(frozen=True)
class MotionModels:
    """What stages 1 and 2 learned, and from what.

    Attributes:
        dmps: One DMP per skill id.
        gmr: The GMR expert of the skills with a ``gmr`` section (its alpha not yet
            calibrated).
        gmr_data: Per skill id, one feature dict (group -> ``(T, d)`` array) per execution
            the GMR learned from: the demonstrations', then the autonomous runs'.
        demos: The successful demonstrations
            (:func:`~demo.training.collect.collect_demonstrations`).
        autonomous: The successful autonomous runs
            (:func:`~demo.training.collect.collect_autonomous`).
    """

    dmps: dict[str, CartesianDMP]
    gmr: GMRExpert
    gmr_data: dict[str, list[dict]]
    demos: list[dict]
    autonomous: list[dict]


def learn_motion(
    task: TaskDefinition, scenario: Scenario, workers: int, progress: bool
) -> MotionModels:
    """Stages 1 and 2 in ``scenario`` (at the training rates): demonstrations, their DMPs,
    autonomous runs of those, and the GMR from both."""
    plan = task.training
    demos = collect_demonstrations(task, scenario, workers, progress)
    records = [d["records"] for d in demos]
    dmps = fit_dmps(task, records)
    gmr_data: dict[str, list[dict]] = {s.id: [] for s in task.skills}
    for rec in records:
        for i, skill in enumerate(task.skills):
            gmr_data[skill.id].append(rec[i].features)
    autonomous = collect_autonomous(task, scenario, dmps, workers, progress)
    for run in autonomous:
        for skill, feats in run["features"].items():
            gmr_data[skill].append(feats)
    alpha = DEFAULT_ALPHA if scenario.monitor.alpha is None else scenario.monitor.alpha
    gmr = fit_task_gmr(task, gmr_data, alpha=alpha, seed=plan.seed)
    return MotionModels(dmps, gmr, gmr_data, demos, autonomous)


def fit_dmps(task: TaskDefinition, records: list[list]) -> dict[str, CartesianDMP]:
    """One DMP per skill from every demonstration of it (learned in its object frame)."""
    dmps = {}
    for i, skill in enumerate(task.skills):
        demos = [rec[i].demonstration() for rec in records]
        poses = [rec[i].object_pose for rec in records]
        dmp = CartesianDMP(
            n_basis=task.training.dmp_basis,
            alpha_err=task.training.phase_stop_gain,
            max_substep=DMP_SUBSTEP,
        )
        dmps[skill.id] = dmp.fit(demos, object_poses=poses)
    return dmps


def fit_task_gmr(
    task: TaskDefinition, episodes: dict[str, list[dict]], alpha: float, seed: int
) -> GMRExpert:
    """The GMR expert of every skill with a ``gmr`` section, from its episodes' features."""
    specs = {s.id: s.gmr_spec() for s in task.skills if s.gmr is not None}
    return GMRExpert.fit({k: episodes[k] for k in specs}, specs, alpha=alpha, seed=seed)
