"""A model directory builds the task's whole monitor and says what each skill must be fed."""

import json
from pathlib import Path

import numpy as np
import pytest

from demo.config.scenario import nominal_scenario
from demo.config.task import load_task
from demo.training.manifest import manifest_data
from detectors import Monitor, Observation
from detectors.io import FormatVersionError

REPO = Path(__file__).resolve().parents[1]
TASKS = ("pouring", "box_grasping")


@pytest.mark.parametrize("task", TASKS)
def test_the_shipped_manifest_is_what_the_task_files_and_models_give(task):
    directory = REPO / "models" / task
    expected = manifest_data(load_task(task), nominal_scenario(task), directory)
    shipped = json.loads((directory / "monitor.json").read_text())
    assert shipped == json.loads(json.dumps(expected)), (
        f"rewrite it with `python -m demo.training.manifest {task}`"
    )


@pytest.mark.needs_models
@pytest.mark.parametrize("task", TASKS)
def test_a_monitor_from_a_directory_judges_every_skill_of_its_task(task):
    monitor = Monitor.from_directory(REPO / "models" / task)
    expects = monitor.expects()
    assert list(expects) == [s.id for s in load_task(task).skills]
    for skill, spec in expects.items():
        assert spec["features"]["force"] == {
            "shape": [3],
            "unit": "N",
            "frame": "base",
            "doc": spec["features"]["force"]["doc"],
        }
        assert spec["features"]["pos_rel"]["unit"] == "m"
        assert spec["features"]["pos_rel"]["frame"] == spec["feature_frame"]
        scenario = nominal_scenario(task)  # the rates the models were evaluated at
        assert spec["monitor_hz"] == pytest.approx(scenario.rates.monitor_hz)
        assert spec["camera_hz"] == pytest.approx(scenario.camera.rate_hz)
        features = {g: np.zeros(f["shape"]) for g, f in spec["features"].items()}
        frame = np.full(spec["frame_shape"], 128, np.uint8)
        decision = monitor.step(Observation(0.1, skill, spec["description"], 0.5, features, frame))
        assert set(decision.experts) == {"gmr", "vlm"}
        vlm = decision.experts["vlm"]
        assert vlm.details["raw_confidence"] > 0.0  # a skill the VLM knows
        # A uniform grey frame is nothing like a scene the VLM was trained on: more unusual
        # than 99 % of its validation frames (OOD ratio > 1), so its say shrinks.
        assert vlm.details["ood"] > 1.0
        assert vlm.confidence < vlm.details["raw_confidence"]
    with pytest.raises(ValueError, match="frame must have shape"):
        monitor.step(Observation(0.2, skill, "", 0.5, features, np.zeros((40, 40, 3), np.uint8)))


def test_a_directory_without_a_manifest_names_the_command_that_writes_it(tmp_path):
    with pytest.raises(FormatVersionError, match="python -m demo.training.manifest"):
        Monitor.from_directory(tmp_path)
