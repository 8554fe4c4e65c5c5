"""Write a model directory's ``monitor.json`` (:mod:`detectors.manifest`) from the task files.

``moe-demo train TASK`` writes it with the models. For a model directory without one, or
after a task file's descriptions or expected states changed::

    python -m demo.training.manifest pouring [--models DIR]

The monitor's settings and the camera come from the task's nominal scenario
(``scenarios/TASK/nominal.yaml``), which every scenario of the task extends; the skills'
descriptions, expected states, feature frames and reference orientations from the task file;
the feature groups from the GMR file itself (shapes) and :data:`skills.features.FEATURE_DOCS`
(unit, frame, meaning).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from demo.config.scenario import Scenario, nominal_scenario
from demo.config.task import TaskDefinition, load_task
from demo.run.models import models_dir
from detectors.io import load_gmr_expert
from detectors.manifest import MANIFEST_FILE, MANIFEST_FORMAT, MANIFEST_VERSION
from skills.features import FEATURE_DOCS


def _feature(group: str, dims: int, feature_frame: str) -> dict:
    unit, frame, doc = FEATURE_DOCS[group]
    return {
        "shape": [int(dims)],
        "unit": unit,
        "frame": feature_frame if frame == "object" else frame,
        "doc": doc,
    }


def manifest_data(task: TaskDefinition, scenario: Scenario, directory: Path) -> dict:
    """The manifest of a task's models in ``directory`` (its ``gmr.npz`` gives the shapes)."""
    gmr = load_gmr_expert(directory / "gmr.npz", rebuild_hint=f"moe-demo train {task.name}")
    skills = []
    for skill in task.skills:
        frame = skill.feature_object or skill.object
        model = gmr.models.get(skill.id)
        groups = () if model is None else (*model.spec.inputs, *model.spec.output_groups)
        skills.append(
            {
                "id": skill.id,
                "description": skill.description,
                "feature_frame": frame,
                "features": {g: _feature(g, model.group_dims[g], frame) for g in groups},
                "expected_states": [
                    [e.start, e.end, list(e.states)] for e in skill.expected_states
                ],
                "reference_orientation": [float(v) for v in skill.keyframes[0].quaternion()],
            }
        )
    monitor = scenario.monitor
    camera = scenario.camera
    return {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "task": task.name,
        "monitor": {
            "experts": list(monitor.experts),
            "fusion": monitor.fusion,
            "window": monitor.window,
            "tie_order": list(monitor.tie_order),
            "alpha": gmr.alpha if monitor.alpha is None else monitor.alpha,
            # null: alpha on both sides (the paper's eq. 5; also where a scenario sets alpha)
            "alpha_normal": gmr.alpha_normal if monitor.alpha is None else None,
            "rate_hz": scenario.rates.monitor_hz,
        },
        "camera": None
        if camera is None
        else {"width": camera.width, "height": camera.height, "rate_hz": camera.rate_hz},
        "skills": skills,
    }


def write_manifest(task: TaskDefinition, scenario: Scenario, directory: Path) -> Path:
    """Write ``directory/monitor.json``; returns its path."""
    path = directory / MANIFEST_FILE
    path.write_text(json.dumps(manifest_data(task, scenario, directory), indent=1) + "\n")
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("task", help="task name (scenarios/tasks/TASK.yaml)")
    parser.add_argument("--models", help="model directory (default models/TASK)")
    args = parser.parse_args(argv)
    scenario = nominal_scenario(args.task)
    directory = Path(args.models) if args.models else models_dir(args.task, scenario.models)
    print(write_manifest(load_task(args.task), scenario, directory))


if __name__ == "__main__":
    main()
