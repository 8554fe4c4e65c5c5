"""The fake robot honours the Robot protocol and behaves like a spring-damper."""

import numpy as np
import pytest

from skills.fake_robot import FakeRobot
from skills.robot import Robot


def test_fake_robot_is_a_robot():
    assert isinstance(FakeRobot(), Robot)


def test_reaches_a_setpoint():
    robot = FakeRobot()
    target = robot.tcp_pose()[0] + np.array((0.05, 0.0, 0.0))
    robot.command(target, robot.tcp_pose()[1])
    for _ in range(1000):
        robot.step()
    assert np.linalg.norm(robot.tcp_pose()[0] - target) < 1e-4
    assert robot.time() == pytest.approx(1.0)


def test_wall_force_is_sensed_and_displaces_by_f_over_k():
    wall_x = 0.45

    def wall(t, x):
        return np.array((-5000.0 * max(0.0, x[0] - wall_x), 0.0, 0.0))

    robot = FakeRobot(force_field=wall)
    robot.command(np.array((0.50, 0.0, 0.4)), robot.tcp_pose()[1])
    for _ in range(3000):
        robot.step()
    # Two springs in series: robot 1500 N/m pulling, wall 5000 N/m pushing back.
    expected_force = 1500.0 * 0.05 * 5000.0 / (1500.0 + 5000.0)
    assert robot.wrench()[0] == pytest.approx(-expected_force, rel=0.02)
