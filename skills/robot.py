"""The small interface through which skills drive a robot.

Anything that offers these methods can run our skills and be monitored: the PyBullet worlds in
``robots/``, the :class:`skills.fake_robot.FakeRobot` used by fast tests, or a user's own arm.

Conventions (every implementation must follow them):
    * SI units: m, s, rad, N, Nm.
    * All poses and twists are in the robot base frame.
    * Quaternions are ``(x, y, z, w)``, unit norm.
    * The wrench is the external wrench acting on the tool at the TCP, ``[f (N), tau (Nm)]``,
      with the weights of the tool and of the known payload compensated (zero in free air).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Robot(Protocol):
    """A torque- or impedance-controlled arm with a TCP, a wrist wrench and a camera."""

    @property
    def control_period(self) -> float:
        """Seconds advanced by one :meth:`step`."""
        ...

    def time(self) -> float:
        """Seconds since the episode began."""
        ...

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) in m and orientation quaternion (4,) xyzw, base frame."""
        ...

    def tcp_twist(self) -> np.ndarray:
        """TCP twist (6,): linear velocity (m/s) then angular velocity (rad/s), base frame."""
        ...

    def wrench(self) -> np.ndarray:
        """External wrench on the tool (6,): force (N) then torque (Nm), base frame."""
        ...

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Pose (position (3,), quaternion xyzw (4,)) of a named scene object, base frame.

        Raises:
            KeyError: If the scene has no object of that name.
        """
        ...

    def set_gains(self, stiffness: np.ndarray, damping: np.ndarray | None = None) -> None:
        """Cartesian stiffness (6,) in N/m and Nm/rad; damping (6,) or None for critical."""
        ...

    def command(
        self,
        position: np.ndarray,
        orientation: np.ndarray,
        twist: np.ndarray | None = None,
    ) -> None:
        """Set the Cartesian setpoint held until the next command (pose, optional twist)."""
        ...

    def step(self) -> None:
        """Advance one control period under the current setpoint."""
        ...

    def render(self) -> np.ndarray:
        """A camera frame, H x W x 3 uint8 RGB (costly: call only when the camera is due)."""
        ...
