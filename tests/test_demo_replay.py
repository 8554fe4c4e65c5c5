"""moe-demo replay: a recorded episode run offline through the monitor reproduces every logged
decision, and a swapped model shows up as mismatches."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from demo.analysis.replay import observations, replay
from demo.cli.main import main
from demo.run.episode import run_episode
from demo.run.options import RunOptions
from demo.run.recorder import EpisodeRecorder
from demo.run.rollout import load_inputs
from detectors import load_gmr_expert, save_gmr_expert
from detectors.contracts import Observation
from skills.executor import Tick

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def locked_slides_log(tmp_path_factory):
    """An open-loop box-grasping episode whose slides lock (alarm about 4.2 s), with frames."""
    inputs = load_inputs(REPO / "scenarios/box_grasping/slides_locked.yaml")
    torch.set_num_threads(inputs.scenario.monitor.inference_threads)
    path = tmp_path_factory.mktemp("replay") / "locked.npz"
    run_episode(inputs, 0, "none", path, options=RunOptions(log_frames=True))
    return path


@pytest.mark.needs_models
def test_a_replayed_episode_reproduces_every_logged_decision(locked_slides_log):
    log = np.load(locked_slides_log)
    assert list(log["skill_names"]) == ["approach", "push_down", "move_closer", "rotate"]
    assert log["frames"].dtype == np.uint8 and len(log["frames"]) == len(log["frame_tick"]) > 50
    report = replay(locked_slides_log)
    assert report.ticks == len(log["t"]) and report.total == 0
    assert report.replayed_first_alarm_t == report.logged_first_alarm_t is not None


@pytest.mark.needs_models
def test_a_swapped_gmr_shows_as_mismatches_and_exit_status_1(locked_slides_log, tmp_path):
    models = tmp_path / "models"
    shutil.copytree(REPO / "models/box_grasping", models)
    gmr = load_gmr_expert(models / "gmr.npz")
    for model in gmr.models.values():
        model.d_max_ = model.d_max_ * 0.5  # thresholds halved: alarms come earlier
    save_gmr_expert(gmr, models / "gmr.npz", gmr.provenance)
    report = replay(locked_slides_log, models)
    assert report.mismatches["gmr/confidence"] > 0 and report.first_mismatch_t is not None
    assert main(["replay", str(locked_slides_log), "--models", str(models)]) == 1


def test_a_log_without_frames_is_refused_with_how_to_record_one(tmp_path, capsys):
    path = tmp_path / "old.npz"
    np.savez(path, t=np.arange(3.0))
    assert main(["replay", str(path)]) == 2
    assert "moe-demo run SCENARIO" in capsys.readouterr().err


def test_the_log_keeps_which_ticks_were_off_the_course_and_replay_hands_it_on():
    # A resumed pour's wait at its retreat pose is judged with the pose off the course; a
    # replay that forgot it would judge the wait's pose against the course and mismatch.
    recorder = EpisodeRecorder(_StillWorld(), ["pour"])
    features = {"pos_rel": np.zeros(3), "force": np.array([0.0, 0.0, -5.5])}  # m, N
    for i, off in enumerate(((), ("pos_rel", "torque"), ())):
        obs = Observation(0.02 * i, "pour", "pour", 0.3, features, None, off)
        recorder(Tick(i, obs.t, "pour", 0.3, "recovery", obs, None))
    log = recorder.arrays()
    np.testing.assert_array_equal(log["off_course/pos_rel"], [0.0, 1.0, 0.0])
    log.update(frame_tick=np.zeros(0, int), frames=np.zeros((0, 8, 8, 3), np.uint8))
    assert [o.off_course for o in observations(log)] == [(), ("pos_rel", "torque"), ()]


def test_the_log_keeps_the_hands_base_pose_and_replay_hands_it_on():
    # The frozen-camera check measures the hand's motion since an image change in an earlier
    # skill execution in the base frame; a replay without the pose would not name that freeze.
    recorder = EpisodeRecorder(_StillWorld(), ["pour"])
    features = {"pos_rel": np.zeros(3), "force": np.array([0.0, 0.0, -5.5])}  # m, N
    pose = (np.array([0.45, -0.02, 0.31]), np.array([1.0, 0.0, 0.0, 0.0]))  # m; x, y, z, w
    for i, given in enumerate((None, pose)):
        obs = Observation(0.02 * i, "pour", "pour", 0.3, features, tcp_pose_base=given)
        recorder(Tick(i, obs.t, "pour", 0.3, "skill", obs, None))
    log = recorder.arrays()
    assert log["tcp_pose_base"].shape == (2, 7) and np.isnan(log["tcp_pose_base"][0]).all()
    log.update(frame_tick=np.zeros(0, int), frames=np.zeros((0, 8, 8, 3), np.uint8))
    first, second = (o.tcp_pose_base for o in observations(log))
    assert first is None
    np.testing.assert_array_equal(np.concatenate(second), np.concatenate(pose))


class _StillWorld:
    """The world state a recorder asks for, of a scene where nothing happens."""

    def ground_truth(self):
        return False

    def harmed(self):
        return False

    def log_values(self):
        return {}
