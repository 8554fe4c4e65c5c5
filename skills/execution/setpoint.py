"""The last commanded setpoint: what every motion of the executor starts from.

Reactions and holds start from the last *commanded* setpoint, not the measured pose: under
impedance control the measured pose is the setpoint plus the deflection ``K^-1 F_ext``, so
restarting from it would give way to a person's push by that deflection (and once more at
every restart).
"""

from __future__ import annotations

import numpy as np

from skills.quaternion import pose_in_frame, quat_conjugate, quat_rotate
from skills.robot import Robot
from skills.supervisor import Setpoint

Pose = tuple[np.ndarray, np.ndarray]  # position (3,) m, quaternion (4,) xyzw


def rotate_twist(q: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """A twist (6,) [v, omega] expressed in axes turned by ``q`` (both halves rotated)."""
    return np.concatenate((quat_rotate(q, twist[:3]), quat_rotate(q, twist[3:])))


class SetpointCommander:
    """Sends setpoints to the robot and remembers the last one (base frame).

    Args:
        robot: The robot commanded.

    Attributes:
        setpoint: The last command as :data:`skills.supervisor.Setpoint` (``position`` m,
            ``quaternion``, ``linear_velocity`` m/s, ``angular_velocity`` rad/s), the start
            state of the supervisor's motions; None before the first command.
    """

    def __init__(self, robot: Robot):
        self.robot = robot
        self.setpoint: Setpoint | None = None

    def command(self, p: np.ndarray, q: np.ndarray, v=None, w=None) -> None:
        """Send a setpoint (pose, twist; at rest if ``v``, ``w`` are None) and remember it."""
        v = np.zeros(3) if v is None else v
        w = np.zeros(3) if w is None else w
        self.setpoint = {
            "position": p,
            "quaternion": q,
            "linear_velocity": v,
            "angular_velocity": w,
        }
        self.robot.command(p, q, np.concatenate((v, w)))

    def pose(self) -> Pose:
        """The last commanded pose (a command must have been sent)."""
        return self.setpoint["position"], self.setpoint["quaternion"]

    def twist(self) -> np.ndarray:
        """The last commanded twist (6,) [v m/s, omega rad/s] (a command must have been sent)."""
        return np.concatenate((self.setpoint["linear_velocity"], self.setpoint["angular_velocity"]))

    def hold(self) -> None:
        """Command the last setpoint's pose at rest (the measured pose before any command)."""
        p, q = self.robot.tcp_pose() if self.setpoint is None else self.pose()
        self.command(p, q)

    def in_frame(self, frame: Pose) -> tuple[Pose, np.ndarray]:
        """The last setpoint's pose and twist in the frame whose base-frame pose is ``frame``
        (the twist in that frame's axes)."""
        pose = pose_in_frame(*self.pose(), *frame)
        return pose, rotate_twist(quat_conjugate(frame[1]), self.twist())
