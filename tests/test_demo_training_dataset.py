"""The VLM dataset file: episodes survive a write and read; unlabelled frames (a spill the
camera does not show) stay in the file and are left out of training."""

import numpy as np

from demo.training.calibrate import threshold_summary
from demo.training.dataset import UNLABELLED, label_index, labelled, read_dataset, write_dataset
from demo.training.pipeline import MODEL_LIBRARIES, library_versions


def episode(labels: list[int]) -> dict:
    n = len(labels)
    return {
        "frames": np.arange(n * 12, dtype=np.uint8).reshape(n, 2, 2, 3),
        "labels": np.asarray(labels),
        "texts": [f"pour {i}" for i in range(n)],
        "skills": ["pour"] * n,
        "progress": np.linspace(0.0, 1.0, n),
        "gmr": np.zeros((5, 3)),  # per monitor tick: not per frame
    }


def test_unlabelled_frames_are_dropped_with_their_text_skill_and_progress():
    ep = episode([0, UNLABELLED, 1, UNLABELLED, 2])
    kept = labelled(ep)
    assert kept["labels"].tolist() == [0, 1, 2]
    assert kept["texts"] == ["pour 0", "pour 2", "pour 4"]
    assert kept["progress"].tolist() == [0.0, 0.5, 1.0]
    assert np.array_equal(kept["frames"], ep["frames"][[0, 2, 4]])
    assert kept["gmr"].shape == (5, 3)
    assert ep["labels"].tolist() == [0, UNLABELLED, 1, UNLABELLED, 2]  # the input is kept


def test_a_label_is_stored_as_its_class_index_or_unlabelled():
    assert [label_index(x) for x in ("pre", "effect", "unsatisfied", None)] == [0, 1, 2, -1]


def test_the_dataset_file_keeps_unlabelled_frames(tmp_path):
    path = tmp_path / "data.npz"
    write_dataset(path, [episode([0, UNLABELLED]), episode([2])])
    back = read_dataset(path)
    assert [e["labels"].tolist() for e in back] == [[0, UNLABELLED], [2]]
    assert back[0]["texts"] == ["pour 0", "pour 1"]


def test_the_provenance_names_the_installed_version_of_every_model_library():
    import sklearn
    import torch

    versions = library_versions()
    assert set(versions) == set(MODEL_LIBRARIES)
    assert versions["scikit-learn"] == sklearn.__version__
    assert versions["torch"] == torch.__version__
    assert library_versions(["no-such-distribution-xyz"]) == {
        "no-such-distribution-xyz": "not installed"
    }


def test_the_threshold_summary_counts_what_the_floor_set():
    report = {
        "min_threshold": 2.5,
        "components": 10,
        "modalities": {
            "distance": {"training_max": [0.5, 1.0, 1.7], "set_by_floor": 10},
            "force": {"training_max": [2.6, 3.0, 4.2], "set_by_floor": 0},
        },
    }
    line = threshold_summary({"pour": report})
    assert "10 of 20 the training maximum" in line
    assert "10 raised to the floor" in line
    assert "pour/force max 4.20" in line
