"""Teaching the monitor from episodes another executor recorded (``moe-demo adapt --logs``):
what a log teaches, which logs are left out and why, and what the command refuses."""

import subprocess
import sys

import numpy as np
import pytest

from demo.config.task import load_task
from demo.errors import UserError
from demo.run.recorder import PHASES
from demo.training.adapt_logs import log_files, run_from_log
from detectors.shipped import resolve_model_dir
from detectors.taught import load_taught

BOX = load_task("box_grasping")


@pytest.fixture(scope="module")
def box_log(tmp_path_factory):
    """One nominal box grasping episode as `moe-demo run` logs it (dev episode 0, watched)."""
    out = tmp_path_factory.mktemp("logs")
    result = subprocess.run(
        [sys.executable, "-m", "demo", "run", "box_grasping/nominal.yaml", "--policy", "none",
         "--episodes", "1", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    (path,) = log_files([out])
    return path


def _altered(path, tmp_path, **changes):
    """The log at ``path`` with some columns changed (a function of the column)."""
    log = dict(np.load(path, allow_pickle=False))
    for key, change in changes.items():
        log[key] = change(log[key].copy())
    out = tmp_path / f"altered_{'_'.join(changes)}.npz"
    np.savez(out, **log)
    return out


def test_a_nominal_log_teaches_each_skills_ticks_and_the_frames_they_saw(box_log):
    run = run_from_log(box_log, BOX, 0)
    log = np.load(box_log)
    assert run.success and run.why == ""
    in_skill = log["phase"] == PHASES.index("skill")
    for i, skill in enumerate(s.id for s in BOX.skills):
        ticks = in_skill & (log["skill"] == i)
        np.testing.assert_array_equal(run.features[skill]["force"], log["feature/force"][ticks])
    # The settle ticks after the last skill teach nothing: they are not the skill's course.
    assert sum(len(f["force"]) for f in run.features.values()) == in_skill.sum() < len(log["t"])
    # Every frame that arrived in a skill, at the progress of the tick it arrived at.
    kept = in_skill[log["frame_tick"]]
    assert len(run.frames) == kept.sum() > 50
    np.testing.assert_array_equal(run.frame_progress, log["progress"][log["frame_tick"][kept]])
    assert set(run.frame_skill) == {s.id for s in BOX.skills}


def test_logs_that_are_not_nominal_are_left_out_with_their_reason(box_log, tmp_path):
    t = np.load(box_log)["t"]

    def from_tick(k):
        return lambda column: np.where(np.arange(len(column)) >= k, 1.0, column)

    harmed = run_from_log(_altered(box_log, tmp_path, harmed=from_tick(100)), BOX, 1)
    assert not harmed.success and f"harmed at {t[100]:.2f} s" in harmed.why
    anomaly = run_from_log(_altered(box_log, tmp_path, ground_truth=from_tick(50)), BOX, 2)
    assert not anomaly.success and f"an anomaly from {t[50]:.2f} s" in anomaly.why
    reacted = run_from_log(_altered(box_log, tmp_path, phase=from_tick(200)), BOX, 3)
    assert not reacted.success and "the supervisor acted" in reacted.why

    def cut_after_first_skill(column):
        return np.where(column > 0, 0, column)  # every tick relabelled as the first skill

    short = run_from_log(_altered(box_log, tmp_path, skill=cut_after_first_skill), BOX, 4)
    assert not short.success and "ended before push_down" in short.why


def test_adapt_from_logs_adds_one_execution_per_skill_and_leaves_out_the_harmed(box_log, tmp_path):
    harmed = _altered(box_log, tmp_path, harmed=lambda c: np.ones_like(c))
    out = tmp_path / "taught"
    result = subprocess.run(
        [sys.executable, "-m", "demo", "adapt", "box_grasping", "--logs", str(box_log),
         str(harmed), "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "harmed at" in result.stdout and "1 of 2 runs taught" in result.stdout
    base = load_taught(resolve_model_dir("box_grasping") / "taught.npz")
    taught = load_taught(out / "taught.npz")
    log = np.load(box_log)
    for i, skill in enumerate(s.id for s in BOX.skills):
        assert len(taught.executions[skill]) == len(base.executions[skill]) + 1
        ticks = (log["phase"] == 0) & (log["skill"] == i)
        np.testing.assert_array_equal(
            taught.executions[skill][-1]["pos_rel"], log["feature/pos_rel"][ticks]
        )
    assert str(box_log.resolve()) in (out / "provenance.json").read_text()


@pytest.mark.parametrize(
    "args, said",
    [
        (["--logs", "no/such/dir"], "no/such/dir: no such episode log or directory of logs"),
        (["--logs", "LOG", "--runs", "3"], "--runs counts simulated runs of --scenario"),
        (["--logs", "LOG", "--models", "no/such/models"], "no/such/models"),
    ],
)
def test_adapt_refuses_what_it_cannot_teach_with_status_2(args, said, box_log, tmp_path):
    args = [str(box_log) if a == "LOG" else a for a in args]
    result = subprocess.run(
        [sys.executable, "-m", "demo", "adapt", "box_grasping", *args, "--out",
         str(tmp_path / "m")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2 and said in result.stderr
    assert not (tmp_path / "m").exists()


def test_a_log_of_another_task_or_no_log_is_refused(box_log, tmp_path):
    with pytest.raises(UserError, match="not of task 'pouring'"):
        run_from_log(box_log, load_task("pouring"), 0)
    stray = tmp_path / "stray.npz"
    np.savez(stray, x=np.zeros(3))
    with pytest.raises(UserError, match="not an episode log of this project"):
        run_from_log(stray, BOX, 0)
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="no episode logs"):
        log_files([tmp_path / "empty"])
