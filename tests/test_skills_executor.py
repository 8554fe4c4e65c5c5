"""Task executor and supervisor on the fake robot (no simulator)."""

import numpy as np
import pytest

from detectors.competence import Unfamiliarity
from detectors.contracts import Decision, ExpertOutput
from detectors.sensor_health import SensorFault
from skills.dmp import CartesianDMP, Demonstration
from skills.executor import ExecutorSettings, TaskExecutor
from skills.fake_robot import FakeRobot
from skills.keyframes import ReferenceMotion
from skills.library import ExpectedState, Keyframe, RelativePose, SkillDefinition
from skills.motion import MotionLimits
from skills.supervisor import SupervisorConfig, make_policy

OBJECT = (np.array((0.5, 0.1, 0.0)), np.array((0.0, 0.0, 0.0, 1.0)))
START = (np.array((0.45, 0.0, 0.4)), np.array((1.0, 0.0, 0.0, 0.0)))

SKILL = SkillDefinition(
    id="reach",
    description="move the tool above the object",
    object="target",
    keyframes=(Keyframe(t=1.0, position=(0.0, 0.0, 0.2)),),
    expected_states=(ExpectedState(0.0, 1.0, ("pre",)),),
    retreat=RelativePose(position=(0.0, -0.1, 0.35)),
)


def _fitted_dmp(skill=SKILL):
    motion = ReferenceMotion.from_keyframes(
        START, [(k.t, np.array(k.position), k.quaternion()) for k in skill.keyframes], OBJECT
    )
    times = np.arange(0.0, motion.duration + 1e-9, 0.01)
    positions, quaternions, _ = motion.sample_many(times)
    demo = Demonstration(times, positions, quaternions)
    return CartesianDMP(max_substep=0.01).fit([demo], object_poses=[OBJECT])


class ScriptedMonitor:
    """Flags an anomaly from time ``t_alarm`` on (a stand-in for detectors.Monitor)."""

    def __init__(self, t_alarm=np.inf):
        self.t_alarm = t_alarm
        self.resets, self.observations = [], []

    def reset(self, skill):
        self.resets.append(skill)

    def step(self, obs):
        self.observations.append(obs)
        alarm = obs.t >= self.t_alarm
        out = ExpertOutput(alarm, 0.9)
        return Decision(alarm, alarm, 0.9, "scripted", {"scripted": out})


def _robot():
    return FakeRobot(position=START[0], orientation=START[1], objects={"target": OBJECT})


def _executor(robot, monitor, policy="none", **settings):
    config = SupervisorConfig(type=policy, hold_time=0.2)
    return TaskExecutor(
        robot,
        [SKILL],
        {"reach": _fitted_dmp()},
        monitor,
        make_policy(config),
        config,
        ExecutorSettings(**{"control_steps_per_tick": 50, **settings}),  # 20 Hz at 1 kHz
    )


def test_runs_the_skill_to_its_goal_and_ticks_at_the_monitor_rate():
    robot, monitor = _robot(), ScriptedMonitor()
    outcome = _executor(robot, monitor, settle_time=0.5).run()
    assert outcome.status == "success"
    goal = OBJECT[0] + np.array((0.0, 0.0, 0.2))
    assert np.linalg.norm(robot.tcp_pose()[0] - goal) < 2e-3
    times = np.array([o.t for o in monitor.observations])
    np.testing.assert_allclose(np.diff(times), 0.05, atol=1e-9)
    assert monitor.resets == ["reach"]
    progress = [o.progress for o in monitor.observations]
    assert progress == sorted(progress) and progress[-1] == 1.0


def test_frames_arrive_only_when_the_camera_is_due():
    robot, monitor = _robot(), ScriptedMonitor()
    _executor(robot, monitor, camera_period=0.2).run()
    with_frame = [o.t for o in monitor.observations if o.frame is not None]
    np.testing.assert_allclose(np.diff(with_frame), 0.2, atol=1e-9)
    assert robot.renders == len(with_frame)


def test_features_have_physical_meaning():
    robot, monitor = _robot(), ScriptedMonitor()
    _executor(robot, monitor).run()
    last = monitor.observations[-1].features
    np.testing.assert_allclose(last["pos_rel"], (0.0, 0.0, 0.2), atol=2e-3)
    np.testing.assert_allclose(last["rot_rel"], 0.0, atol=1e-2)
    assert last["force"].shape == (3,) and last["progress"].shape == (1,)


def test_open_loop_policy_logs_but_does_not_stop():
    robot, monitor = _robot(), ScriptedMonitor(t_alarm=0.3)
    assert _executor(robot, monitor, policy="none").run().status == "success"


def test_halt_stops_within_limits_and_ends_halted():
    robot, monitor = _robot(), ScriptedMonitor(t_alarm=0.45)
    outcome = _executor(robot, monitor, policy="halt").run()
    assert outcome.status == "halted"
    assert outcome.reaction_t == pytest.approx(0.45, abs=0.051)
    # At rest (the critically damped TCP settles on the held setpoint during the 0.2 s hold).
    assert np.linalg.norm(robot.tcp_twist()[:3]) < 2e-3
    # It stopped short of the goal: the motion was really interrupted.
    assert robot.tcp_pose()[0][2] > 0.2 + 0.01


def test_a_halt_during_a_push_keeps_resisting_it():
    # The skill has ended and the setpoint rests on its goal; a person then pushes the TCP
    # sideways with 15 N and the monitor flags it: the halt must hold the goal, not the
    # pushed-away pose (which would let the push move the arm twice as far).
    push, t_push, t_alarm = np.array((0.0, 15.0, 0.0)), 2.0, 2.5
    robot = FakeRobot(
        position=START[0],
        orientation=START[1],
        objects={"target": OBJECT},
        force_field=lambda t, x: push if t >= t_push else np.zeros(3),
    )
    executor = _executor(robot, ScriptedMonitor(t_alarm=t_alarm), policy="halt", settle_time=2.0)
    outcome = executor.run()
    assert outcome.status == "halted" and outcome.reaction_t >= t_alarm
    goal = OBJECT[0] + np.array(SKILL.keyframes[-1].position)
    deflection = robot.tcp_pose()[0] - goal
    # K = 1500 N/m: the arm yields F/K = 10 mm, once.
    np.testing.assert_allclose(deflection, push / SKILL.stiffness[1], atol=0.5e-3)


def test_halt_from_0_3_m_s_respects_acceleration_and_jerk_limits():
    limits = MotionLimits(max_linear_acceleration=2.0, max_linear_jerk=20.0)
    robot = FakeRobot(control_period=0.001)
    robot.v = np.array((0.3, 0.0, 0.0))
    policy = make_policy(SupervisorConfig(type="halt", limits=limits))
    motion = policy.react(robot, SKILL)
    velocities = []
    finished = False
    while not finished:
        _, _, v, _, finished = motion.step()
        velocities.append(v[0])
    v = np.array(velocities)
    acc = np.diff(v) / 0.001
    jerk = np.diff(acc) / 0.001
    assert abs(v[-1]) < 1e-9
    assert np.abs(acc).max() <= 2.0 * 1.001
    assert np.abs(jerk).max() <= 20.0 * 1.001


def test_retreat_goes_to_the_retreat_pose_in_the_object_frame():
    robot, monitor = _robot(), ScriptedMonitor(t_alarm=0.5)
    outcome = _executor(robot, monitor, policy="retreat").run()
    assert outcome.status == "halted"
    target = OBJECT[0] + np.array((0.0, -0.1, 0.35))
    assert np.linalg.norm(robot.tcp_pose()[0] - target) < 5e-3


def test_phase_stopping_slows_progress_while_held():
    def wall(t, x):  # a stiff wall 5 cm below the start holds the robot back
        return np.array((0.0, 0.0, 20000.0 * max(0.0, 0.35 - x[2])))

    free, held = ScriptedMonitor(), ScriptedMonitor()
    _executor(_robot(), free).run()
    robot = FakeRobot(
        position=START[0], orientation=START[1], objects={"target": OBJECT}, force_field=wall
    )
    config = SupervisorConfig(hold_time=0.2)
    skill = SkillDefinition(**{**SKILL.__dict__, "timeout_factor": 1.5})
    outcome = TaskExecutor(
        robot, [skill], {"reach": _fitted_dmp()}, held, make_policy(config), config
    ).run()
    assert outcome.status == "timeout"
    p_free = [o.progress for o in free.observations if o.t <= 1.0][-1]
    p_held = [o.progress for o in held.observations if o.t <= 1.0][-1]
    assert p_held < 0.7 * p_free


def test_diverged_state_ends_the_episode():
    def explode(t, x):
        return np.array((np.nan if t > 0.2 else 0.0, 0.0, 0.0))

    robot = FakeRobot(
        position=START[0], orientation=START[1], objects={"target": OBJECT}, force_field=explode
    )
    outcome = TaskExecutor(robot, [SKILL], {"reach": _fitted_dmp()}, ScriptedMonitor()).run()
    assert outcome.status == "diverged"


def test_missing_dmp_is_a_clear_error():
    with pytest.raises(ValueError, match="no DMP for skills"):
        TaskExecutor(_robot(), [SKILL], {})


def test_the_monitor_ticks_on_a_whole_number_of_control_steps():
    with pytest.raises(ValueError, match="whole number >= 1, got 1.5"):
        TaskExecutor(
            _robot(),
            [SKILL],
            {"reach": _fitted_dmp()},
            settings=ExecutorSettings(control_steps_per_tick=1.5),
        )


class UnfamiliarMonitor(ScriptedMonitor):
    """Reports an unfamiliar setup (a bottle never taught) from time ``t_alarm`` on."""

    def step(self, obs):
        self.observations.append(obs)
        new = obs.t >= self.t_alarm
        part = Unfamiliarity("gmr", "weight (held_weight)", 1.4, "N", True)
        out = ExpertOutput(False, 0.0 if new else 0.9, unfamiliar=(part,) if new else ())
        return Decision(
            False, False, 0.9, "scripted", {"scripted": out}, (), new, (part,) if new else ()
        )


def test_an_unfamiliar_setup_halts_by_default_and_says_what_was_new():
    robot, monitor = _robot(), UnfamiliarMonitor(t_alarm=0.3)
    outcome = _executor(robot, monitor, policy="retreat").run()
    assert outcome.status == "halted"
    assert "unfamiliar setup: gmr weight (held_weight) +1.4 N" in outcome.reason
    assert outcome.unfamiliar is not None and outcome.reaction_t == pytest.approx(0.3, abs=0.06)
    # A halt, not the retreat: the arm stops within 5 cm of where it was, short of the goal.
    goal = OBJECT[0] + np.array((0.0, 0.0, 0.2))
    assert np.linalg.norm(robot.tcp_pose()[0] - goal) > 0.05


def test_on_unfamiliar_continue_lets_the_competent_experts_decide():
    robot, monitor = _robot(), UnfamiliarMonitor(t_alarm=0.3)
    config = SupervisorConfig(type="retreat", hold_time=0.2, on_unfamiliar="continue")
    executor = TaskExecutor(
        robot, [SKILL], {"reach": _fitted_dmp()}, monitor, make_policy(config), config,
        ExecutorSettings(control_steps_per_tick=50, settle_time=0.2),
    )  # fmt: skip
    outcome = executor.run()
    assert outcome.status == "success" and outcome.unfamiliar is None


class FaultMonitor(ScriptedMonitor):
    """Names the camera failing from ``t_alarm`` on; ``blind``: no expert is left then."""

    def __init__(self, t_alarm, blind=False):
        super().__init__(t_alarm)
        self.blind = blind

    def step(self, obs):
        self.observations.append(obs)
        failing = obs.t >= self.t_alarm
        faults = (SensorFault("camera", "frozen", 12.0, "mm moved"),) if failing else ()
        out = ExpertOutput(False, 0.0 if failing else 0.9)
        return Decision(
            False, False, 0.9, "scripted", {"scripted": out},
            sensor_faults=faults, blind=failing and self.blind,
        )  # fmt: skip


def _fault_executor(robot, monitor, **supervisor):
    config = SupervisorConfig(type="retreat", hold_time=0.2, **supervisor)
    return TaskExecutor(
        robot, [SKILL], {"reach": _fitted_dmp()}, monitor, make_policy(config), config,
        ExecutorSettings(control_steps_per_tick=50, settle_time=0.2),
    )  # fmt: skip


def test_a_failing_sensor_goes_on_by_default_on_the_sensors_that_remain():
    outcome = _fault_executor(_robot(), FaultMonitor(t_alarm=0.3)).run()
    assert outcome.status == "success" and outcome.sensor_fault is None


def test_no_expert_left_halts_whatever_on_sensor_fault_says_and_names_the_sensor():
    robot = _robot()
    outcome = _fault_executor(robot, FaultMonitor(t_alarm=0.3, blind=True)).run()
    assert outcome.status == "halted" and outcome.reaction_t == pytest.approx(0.3, abs=0.06)
    assert "no expert left that can judge: camera frozen (12 mm moved)" in outcome.reason
    assert outcome.sensor_fault == "camera frozen (12 mm moved)"
    goal = OBJECT[0] + np.array((0.0, 0.0, 0.2))
    assert np.linalg.norm(robot.tcp_pose()[0] - goal) > 0.05  # a halt short of the goal


def test_on_sensor_fault_halt_stops_on_the_first_failing_sensor():
    monitor = FaultMonitor(t_alarm=0.3)
    outcome = _fault_executor(_robot(), monitor, on_sensor_fault="halt").run()
    assert outcome.status == "halted" and "a failing sensor: camera frozen" in outcome.reason
    with pytest.raises(ValueError, match="on_sensor_fault: unknown response 'retry'"):
        SupervisorConfig(type="retreat", on_sensor_fault="retry")


def test_on_unfamiliar_refuses_an_unknown_response():
    with pytest.raises(ValueError, match="on_unfamiliar: unknown response 'retry'"):
        SupervisorConfig(type="retreat", on_unfamiliar="retry")


class StuckWristMonitor(ScriptedMonitor):
    """Names the wrist stuck on the first ``ticks`` ticks of the episode."""

    def __init__(self, ticks):
        super().__init__()
        self.ticks = ticks

    def step(self, obs):
        self.observations.append(obs)
        stuck = len(self.observations) <= self.ticks
        faults = (SensorFault("wrist", "stuck on z", -1.5, "N"),) if stuck else ()
        out = ExpertOutput(False, 0.9)
        return Decision(False, False, 0.9, "scripted", {"scripted": out}, sensor_faults=faults)


def test_a_force_reference_read_from_a_stuck_wrist_is_read_again():
    """A weight hangs from the tool from the start (3 N, growing 1 N/s): the reference of the
    skill's first ticks, named stuck, is not kept; the first sound tick's is."""
    robot = FakeRobot(
        position=START[0],
        orientation=START[1],
        objects={"target": OBJECT},
        force_field=lambda t, x: np.array([0.0, 0.0, -3.0 - t]),
    )
    monitor = StuckWristMonitor(ticks=3)
    _executor(robot, monitor).run()
    weights = [float(o.features["held_weight"][0]) for o in monitor.observations]
    sound = monitor.observations[3]
    assert weights[3] == pytest.approx(-float(sound.features["force"][2]))  # N
    assert weights[-1] == weights[3] != weights[0]


def test_a_reflex_ends_the_episode_there_and_says_which_joint():
    from robots.reflexes import Reflex

    robot = _robot()
    tripped = Reflex(4, "velocity", 2.3, 2.175, 0.4)
    robot.reflex = lambda: tripped if robot.time() >= 0.4 else None
    outcome = _executor(robot, ScriptedMonitor(), policy="retreat").run()
    assert outcome.status == "reflex" and outcome.t == pytest.approx(0.4)
    assert outcome.reason == "reflex: joint 4 velocity 2.3 rad/s beyond 2.175 at 0.40 s"
