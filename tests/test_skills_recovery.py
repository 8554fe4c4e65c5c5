"""The recover policy on the fake robot: retreat, re-perceive, settle, retry, abort."""

from dataclasses import replace

import numpy as np
import pytest

from detectors.contracts import Decision, ExpertOutput
from skills.executor import ExecutorSettings, TaskExecutor
from skills.fake_robot import FakeRobot
from skills.features import POSE_DEPENDENT_GROUPS
from skills.quaternion import pose_compose
from skills.supervisor import SupervisorConfig, make_policy
from tests.test_skills_executor import OBJECT, SKILL, START, _fitted_dmp

GOAL_IN_OBJECT = np.array((0.0, 0.0, 0.2))  # SKILL's last keyframe, m
MOVED = (OBJECT[0] + np.array((0.05, -0.04, 0.0)), OBJECT[1])  # the object, 6.4 cm away


class Monitor:
    """Says "anomaly" when ``alarm(observation)`` is true; counts the executions it was
    reset for."""

    def __init__(self, alarm):
        self.alarm = alarm
        self.resets = []

    def reset(self, skill):
        self.resets.append(skill)

    def step(self, obs):
        flag = bool(self.alarm(obs))
        return Decision(flag, flag, 0.9, "scripted", {"scripted": ExpertOutput(flag, 0.9)})


class TickLog:
    def __init__(self):
        self.ticks = []

    def __call__(self, tick):
        self.ticks.append(tick)

    def column(self, name):
        return np.array([getattr(t, name) for t in self.ticks])


def _run(
    alarm,
    skill=SKILL,
    moved=False,
    max_retries=2,
    settle_time=0.3,
    settle_timeout=3.0,
    force_field=None,
):
    robot = FakeRobot(
        position=START[0],
        orientation=START[1],
        objects={"target": OBJECT},
        force_field=force_field,
    )
    monitor = Monitor(alarm)
    log = TickLog()

    def reperceive(name):  # a fresh look finds the object where it now stands
        if moved:
            robot.objects[name] = MOVED

    config = SupervisorConfig(
        type="recover",
        hold_time=0.2,
        max_retries=max_retries,
        settle_time=settle_time,
        settle_timeout=settle_timeout,
    )
    executor = TaskExecutor(
        robot,
        [skill],
        {skill.id: _fitted_dmp(skill)},
        monitor,
        make_policy(config),
        config,
        ExecutorSettings(
            control_steps_per_tick=50,  # 20 Hz at 1 kHz
            settle_time=0.3,
            hooks_post=[log],
            reperceive=reperceive,
        ),
    )
    return executor.run(), robot, monitor, log


def _in_window(t0, t1):
    return lambda obs: t0 <= obs.t < t1


def test_a_retry_after_a_moved_object_reaches_the_new_goal():
    # An alarm at 0.45-0.5 s; the object is found 6.4 cm away when looked at again.
    outcome, robot, _, log = _run(_in_window(0.45, 0.5), moved=True)
    assert outcome.status == "success" and outcome.retries == 1
    assert outcome.reaction_t == pytest.approx(0.45, abs=0.051)
    new_goal = pose_compose(*MOVED, GOAL_IN_OBJECT, OBJECT[1])[0]
    assert np.linalg.norm(robot.tcp_pose()[0] - new_goal) < 2e-3  # m: the DMP's 1 mm + settle
    assert np.linalg.norm(robot.tcp_pose()[0] - (OBJECT[0] + GOAL_IN_OBJECT)) > 0.06


def test_the_retry_waits_until_the_scene_was_normal_for_the_settle_time():
    # The anomaly lasts until 1.5 s (a push that goes on): the retry's first skill tick comes
    # no earlier than 1.5 s + settle_time, and only at the retry's start pose.
    outcome, robot, _, log = _run(_in_window(0.45, 1.5), settle_time=0.3)
    assert outcome.status == "success" and outcome.retries == 1
    t, phase, attempt = log.column("t"), log.column("phase"), log.column("attempt")
    retry_skill = (phase == "skill") & (attempt == 1)
    assert t[retry_skill][0] >= 1.5 + 0.3 - 1e-9
    recovery = t[phase == "recovery"]
    assert recovery[0] > 0.45 and recovery[-1] < t[retry_skill][0]


def test_max_retries_is_honoured_and_the_abort_ends_at_the_safe_pose():
    # The anomaly comes back on every try, once a third of the skill has passed.
    outcome, robot, monitor, log = _run(lambda obs: obs.progress >= 0.3, max_retries=2)
    assert outcome.status == "aborted" and outcome.retries == 2
    assert "try 3 of 3" in outcome.reason
    attempts = log.column("attempt")[log.column("phase") == "skill"]
    assert sorted(set(attempts.tolist())) == [0, 1, 2]
    # The retreat pose (object frame) is the safe pose: reached, and at rest.
    retreat = OBJECT[0] + np.asarray(SKILL.retreat.position)
    assert np.linalg.norm(robot.tcp_pose()[0] - retreat) < 2e-3
    assert np.linalg.norm(robot.tcp_twist()[:3]) < 5e-3  # m/s


def test_no_retries_means_the_first_anomaly_aborts():
    outcome, *_ = _run(_in_window(0.45, 0.5), max_retries=0)
    assert outcome.status == "aborted" and outcome.retries == 0


def test_a_scene_that_does_not_settle_aborts_after_the_timeout():
    outcome, robot, _, log = _run(_in_window(0.45, 100.0), settle_timeout=1.0)
    assert outcome.status == "aborted" and "not judged normal" in outcome.reason
    recovery_t = log.column("t")[log.column("phase") == "recovery"]
    assert recovery_t[-1] - recovery_t[0] < 1.0 + 2.0  # s: the move there, then 1 s of waiting


def test_every_try_is_a_new_monitored_execution_and_the_log_marks_it():
    outcome, _, monitor, log = _run(_in_window(0.45, 0.5))
    assert outcome.status == "success"
    execution, attempt, phase = log.column("execution"), log.column("attempt"), log.column("phase")
    # The first try; the wait at the retry's start; the retry: each begins with a reset.
    assert len(monitor.resets) == 3 == execution.max()
    assert np.all(np.diff(execution) >= 0) and np.all(np.diff(attempt) >= 0)
    skill_ticks = phase == "skill"
    assert set(attempt[skill_ticks & (execution == 1)].tolist()) == {0}
    assert set(execution[skill_ticks & (attempt == 1)].tolist()) == {3}
    assert set(phase[execution == 2].tolist()) == {"recovery"}


def test_a_resumed_skill_goes_on_from_its_phase():
    skill = replace(SKILL, retry="resume")
    outcome, robot, _, log = _run(_in_window(0.45, 0.5), skill=skill)
    assert outcome.status == "success"
    progress, attempt, phase = log.column("progress"), log.column("attempt"), log.column("phase")
    interrupted = progress[(attempt == 0) & (phase == "skill")][-1]
    assert interrupted > 0.2
    retried = progress[(attempt == 1) & (phase == "skill")]
    assert retried[0] >= interrupted - 1e-9  # no restart from 0
    assert np.linalg.norm(robot.tcp_pose()[0] - (OBJECT[0] + GOAL_IN_OBJECT)) < 2e-3


def _draining(t, x):
    """A held bottle that loses 1 N of weight per second (base frame, N)."""
    return np.array((0.0, 0.0, -5.0 + t))


@pytest.mark.parametrize("retry", ["restart", "resume"])
def test_force_change_is_measured_from_the_start_of_the_try_a_resume_keeps(retry):
    """force_change is the force minus its reading at the tick a try from the skill's start
    began: 0 N there; a restarted try takes a new reference, a resumed one keeps the
    interrupted try's (its bottle has lost what it lost), so its first tick already shows
    the loss."""
    skill = replace(SKILL, retry=retry)
    outcome, _, _, log = _run(_in_window(0.45, 0.5), skill=skill, force_field=_draining)
    assert outcome.status == "success"
    ticks = [t for t in log.ticks if t.phase == "skill"]
    force = np.array([t.observation.features["force"] for t in ticks])
    change = np.array([t.observation.features["force_change"] for t in ticks])
    attempt = np.array([t.attempt for t in ticks])
    first = force[attempt == 0][0]
    np.testing.assert_allclose(change[attempt == 0], force[attempt == 0] - first, atol=1e-12)
    np.testing.assert_allclose(change[0], 0.0, atol=1e-12)
    retried = attempt == 1
    reference = force[retried][0] if retry == "restart" else first
    np.testing.assert_allclose(change[retried], force[retried] - reference, atol=1e-12)
    # the retry's first skill tick comes 1.55 s after the first try's (the retreat, the
    # settle): the bottle is 1.55 N lighter by then, which a resume shows and a restart zeroes
    lost = ticks[int(np.argmax(retried))].t - ticks[0].t
    expected = 0.0 if retry == "restart" else lost
    assert change[retried][0][2] == pytest.approx(expected, abs=1e-9)
    assert lost > 1.0
    # held_weight is minus the reference's z force: what the bottle weighed when its try
    # began, constant over the try; a restart weighs the lighter bottle anew
    weight = np.array([t.observation.features["held_weight"] for t in ticks])[:, 0]
    np.testing.assert_allclose(weight[attempt == 0], -first[2], atol=1e-12)
    np.testing.assert_allclose(weight[retried], -reference[2], atol=1e-12)
    assert weight[retried][0] == pytest.approx(-first[2] - (lost - expected), abs=1e-9)


def test_a_resumed_skill_rejoins_its_course_in_motion():
    # The recovery arrives at the interrupted setpoint at its twist and the DMP goes on from
    # that state, so the resumed skill keeps the demonstrated timing: at every progress it is
    # within 6 mm of where an uninterrupted execution was (5.4 mm: the acceleration is not
    # carried over). Resumed from rest it lagged 15 mm, enough for a GMR that regresses the
    # pose on progress (the pour's) to call the resumed skill anomalous.
    skill = replace(SKILL, retry="resume")
    _, _, _, course = _run(lambda obs: False, skill=skill)
    progress = course.column("progress")
    pos_rel = np.array([t.observation.features["pos_rel"] for t in course.ticks])
    outcome, _, _, log = _run(_in_window(0.45, 0.5), skill=skill)
    assert outcome.status == "success"
    resumed = [t for t in log.ticks if t.attempt == 1 and t.phase == "skill"]
    assert resumed[0].progress > 0.4
    lag = [
        np.linalg.norm(
            t.observation.features["pos_rel"]
            - [np.interp(t.progress, progress, pos_rel[:, i]) for i in range(3)]
        )
        for t in resumed
    ]
    assert max(lag) < 6e-3  # m


def test_a_resume_waits_at_the_retreat_pose_of_the_object_found_again():
    # A glass slid 6.4 cm: the arm retreats above where it stood, looks again, moves to the
    # retreat pose above where it stands now, waits there, and resumes at the new goal.
    skill = replace(SKILL, retry="resume")
    outcome, robot, _, log = _run(_in_window(0.45, 0.5), skill=skill, moved=True)
    assert outcome.status == "success" and outcome.retries == 1
    recovery = [t for t in log.ticks if t.phase == "recovery"]
    offsets = [
        np.linalg.norm(t.observation.features["pos_rel"] - skill.retreat.position) for t in recovery
    ]  # m, in the frame of the object found again
    assert sum(d < 2e-3 for d in offsets) * 0.05 >= 0.3  # s at the retreat pose: the wait
    new_goal = pose_compose(*MOVED, GOAL_IN_OBJECT, OBJECT[1])[0]
    assert np.linalg.norm(robot.tcp_pose()[0] - new_goal) < 2e-3
    # The wait (and only the wait) holds the pose off the course: the monitor is told so.
    waiting = [
        t
        for t in recovery
        if np.linalg.norm(t.observation.features["pos_rel"] - skill.retreat.position) < 2e-3
    ]
    assert all(t.observation.off_course == POSE_DEPENDENT_GROUPS for t in waiting[1:-1])
    assert all(not t.observation.off_course for t in log.ticks if t.phase == "skill")


def test_restart_goes_back_to_the_start_pose_in_the_new_object_frame():
    outcome, robot, _, log = _run(_in_window(0.45, 0.5), moved=True)
    first_retry_tick = np.flatnonzero(
        (log.column("attempt") == 1) & (log.column("phase") == "skill")
    )[0]
    p = log.ticks[first_retry_tick].observation.features["pos_rel"]
    start_rel = START[0] - OBJECT[0]  # where the skill began, object frame
    np.testing.assert_allclose(p, start_rel, atol=5e-3)


def test_restart_after_a_mislocated_object_begins_on_the_demonstrated_course():
    # The first look misplaced the object by 8 cm (an overshoot's perception error); the skill
    # began where the robot stood, 8 cm off its demonstrated start relative to the true object.
    # The retry must start where the demonstrations did relative to the object found again,
    # not 8 cm off it, where a GMR on the object-frame pose would keep the wait anomalous.
    offset = np.array((0.0, 0.08, 0.0))
    robot = FakeRobot(
        position=START[0], orientation=START[1], objects={"target": (OBJECT[0] + offset, OBJECT[1])}
    )
    log = TickLog()

    def reperceive(name):
        robot.objects[name] = OBJECT

    config = SupervisorConfig(type="recover", hold_time=0.2, settle_time=0.3, settle_timeout=3.0)
    executor = TaskExecutor(
        robot,
        [SKILL],
        {SKILL.id: _fitted_dmp(SKILL)},
        Monitor(_in_window(0.45, 0.5)),
        make_policy(config),
        config,
        ExecutorSettings(
            control_steps_per_tick=50, settle_time=0.3, hooks_post=[log], reperceive=reperceive
        ),
    )
    outcome = executor.run()
    assert outcome.status == "success" and outcome.retries == 1
    first_retry_tick = np.flatnonzero(
        (log.column("attempt") == 1) & (log.column("phase") == "skill")
    )[0]
    p = log.ticks[first_retry_tick].observation.features["pos_rel"]
    np.testing.assert_allclose(p, START[0] - OBJECT[0], atol=5e-3)  # the demonstrated start
    goal = pose_compose(*OBJECT, GOAL_IN_OBJECT, OBJECT[1])[0]
    assert np.linalg.norm(robot.tcp_pose()[0] - goal) < 2e-3  # the true object's goal, m


def test_an_anomaly_after_the_last_skill_ends_halted_with_nothing_to_retry():
    # Where the final hold begins, from a quiet run (the fake robot is deterministic); then the
    # same run with an alarm 0.1 s into that hold, when no skill is left to try again.
    _, _, _, quiet = _run(lambda obs: False)
    t_hold = quiet.column("t")[quiet.column("phase") == "settle"][0]
    outcome, _, _, log = _run(lambda obs: obs.t >= t_hold + 0.1)
    assert outcome.status == "halted" and "nothing left to retry" in outcome.reason
    assert outcome.retries == 0 and outcome.reaction_t == pytest.approx(t_hold + 0.1, abs=0.051)


def test_a_resume_interrupted_after_its_phase_ended_converges_to_the_goal():
    # The alarm comes at the first tick after the DMP's phase has ended (progress 1, the arm
    # still converging to its goal), and the glass is found 6.4 cm away when looked at again.
    # Nothing is left of the skill but converging: the retry resumes at the end of its phase
    # (its setpoint mapped into the frame found again), the attractor alone pulls it to the
    # new goal, and the task goes on. It used to raise: a DMP reset at progress 1.0.
    skill = replace(SKILL, retry="resume")
    _, _, _, quiet = _run(lambda obs: False, skill=skill)
    running = quiet.column("phase") == "skill"
    t_end = quiet.column("t")[running & (quiet.column("progress") == 1.0)][0]
    assert np.count_nonzero(running & (quiet.column("t") > t_end)) >= 2  # still converging
    outcome, robot, _, log = _run(_in_window(t_end, t_end + 0.05), skill=skill, moved=True)
    assert outcome.status == "success" and outcome.retries == 1
    assert outcome.reaction_t == pytest.approx(t_end, abs=0.051)
    phase, attempt, progress = log.column("phase"), log.column("attempt"), log.column("progress")
    assert progress[(attempt == 0) & (phase == "skill")][-1] == 1.0  # interrupted after the phase
    retried = (attempt == 1) & (phase == "skill")
    assert retried.any() and np.all(progress[retried] == 1.0)  # resumed at the phase's end
    new_goal = pose_compose(*MOVED, GOAL_IN_OBJECT, OBJECT[1])[0]
    assert np.linalg.norm(robot.tcp_pose()[0] - new_goal) < 2e-3  # m
    assert np.linalg.norm(robot.tcp_twist()[:3]) < 5e-3  # m/s: at rest there
