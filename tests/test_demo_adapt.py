"""Adaptation to a new setup: the runs it simulates, how the VLM's frames are labelled and
tuned, and what the command refuses."""

import subprocess
import sys

import numpy as np
import pytest

from demo.config.scenario import load_scenario_and_task
from demo.training.adapt import spread_runs
from detectors import Monitor
from detectors.bench import random_vlm
from detectors.shipped import resolve_model_dir
from detectors.vlm import ExpectedStates
from detectors.vlm_adapt import finetune_vlm, progress_labels

HEAVY = "scenarios/unfamiliar/pouring/heavy_bottle.yaml"


def test_the_runs_reach_both_ends_of_the_setups_fill_range():
    scenario, _ = load_scenario_and_task(HEAVY)
    assert scenario.randomisation.fill_level == (0.75, 0.85)
    fills = [s.randomisation.fill_level for s in spread_runs(scenario, 5)]
    assert fills[0] == (0.75, 0.75) and fills[-1] == (0.85, 0.85)
    np.testing.assert_allclose([f[0] for f in fills], np.linspace(0.75, 0.85, 5))
    (single,) = spread_runs(scenario, 1)
    assert single.randomisation.fill_level == pytest.approx((0.8, 0.8))
    # A value that is no range (the placement's +-3 cm) is drawn per run as always.
    assert all(s.randomisation.object_position == 0.03 for s in spread_runs(scenario, 3))


def test_frames_are_labelled_by_progress_where_one_class_is_expected():
    g = {"pour": ExpectedStates.from_table([(0, 0.3, {"pre"}), (0.3, 0.8, {"pre", "effect"}),
                                            (0.8, 1.0, {"effect"})])}  # fmt: skip
    labels = progress_labels(["pour"] * 4, np.array([0.1, 0.5, 0.9, 1.0]), g, ("pre", "effect"))
    assert labels.tolist() == [0, -1, 1, 1]  # the transition interval is left out


def test_a_fine_tune_moves_the_vlm_towards_the_labels_and_keeps_its_calibration():
    model = random_vlm(img_size=16, seed=3)
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (40, 16, 16, 3), dtype=np.uint8)
    frames[:20] //= 4  # two kinds of frame: dark ones "pre", bright ones "effect"
    labels = np.array([0] * 20 + [1] * 20)
    texts = ["pour the juice into the glass"] * 40

    def accuracy(m):
        return np.mean([m.predict_proba(f, t).argmax() == y
                        for f, t, y in zip(frames, texts, labels, strict=True)])  # fmt: skip

    tuned, report = finetune_vlm(model, frames, texts, labels)
    assert report["frames_used"] == 40 and np.isfinite(report["last_loss"])
    assert accuracy(tuned) >= 0.8 and accuracy(tuned) > accuracy(model)
    assert tuned.temperature == model.temperature and tuned.ood_band == model.ood_band
    # The trained weights are a copy's: the model given is left as it was.
    assert accuracy(random_vlm(img_size=16, seed=3)) == accuracy(model)


def test_monitor_adapt_needs_the_taught_executions():
    monitor = Monitor({"g": _Silent()})
    with pytest.raises(ValueError, match="taught executions"):
        monitor.adapt({"pour": []})


class _Silent:
    name = "g"

    def reset(self, skill):
        pass

    def step(self, obs):
        raise AssertionError("not stepped")


def test_adapt_refuses_a_scenario_of_another_task_with_status_2(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "demo", "adapt", "box_grasping", "--scenario", HEAVY,
         "--runs", "1", "--out", str(tmp_path / "m")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2
    assert "the scenario's task is 'pouring', not 'box_grasping'" in result.stderr
    assert not (tmp_path / "m").exists()


@pytest.mark.slow
def test_one_adaptation_run_teaches_the_gmr_a_heavier_bottle(tmp_path):
    out = tmp_path / "heavy"
    result = subprocess.run(
        [sys.executable, "-m", "demo", "adapt", "pouring", "--scenario", HEAVY, "--runs", "1",
         "--out", str(out), "--workers", "1", "--quiet"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    from detectors.taught import load_taught

    base = load_taught(resolve_model_dir("pouring") / "taught.npz")
    taught = load_taught(out / "taught.npz")
    assert len(taught.executions["pour"]) == len(base.executions["pour"]) + 1
    weights = [e["held_weight"][0, 0] for e in taught.executions["pour"]]
    # The 0.42 kg bottle, 80 % full, weighs about 1.7 N more than the trained bottle at 80 %.
    assert max(weights) - max(w for w in weights[:-1]) > 1.0
    prov = (out / "provenance.json").read_text()
    assert '"adaptations"' in prov and '"stream_word"' in prov
