"""A robot without a simulator: a Cartesian point mass under impedance control.

It follows the same protocol as the PyBullet arm (:class:`skills.robot.Robot`), so executor,
supervisor and monitor tests run in milliseconds. Dynamics per control step (semi-implicit
Euler, base frame):

    m a     = K_p (x_d - x) + D_p (v_d - v) + f_ext(t, x)
    I alpha = K_r log(q_d q^-1) + D_r (w_d - w)

with critical damping by default. ``f_ext`` is a user callback (e.g. a wall or a push) whose
value is also what :meth:`FakeRobot.wrench` reports, as a real wrist sensor would.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from skills.quaternion import quat_error, quat_from_rotvec, quat_multiply

ForceField = Callable[[float, np.ndarray], np.ndarray]


class FakeRobot:
    """A point-mass TCP with a settable force field, objects and a synthetic camera.

    Args:
        control_period: Seconds per :meth:`step`.
        position: Initial TCP position (3,), m.
        orientation: Initial quaternion xyzw (4,).
        mass: Translational inertia, kg.
        inertia: Rotational inertia, kg m^2.
        force_field: ``f(t, x) -> (3,)`` external force on the TCP in N, or None.
        objects: Named object poses ``{name: (position, quaternion)}``.
        frame_shape: Shape of the frames :meth:`render` returns.
    """

    def __init__(
        self,
        control_period: float = 0.001,
        position: np.ndarray | None = None,
        orientation: np.ndarray | None = None,
        mass: float = 2.0,
        inertia: float = 0.05,
        force_field: ForceField | None = None,
        objects: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
        frame_shape: tuple[int, int, int] = (64, 64, 3),
    ):
        self._dt = control_period
        self.x = np.array((0.45, 0.0, 0.4)) if position is None else np.asarray(position, float)
        self.q = (
            np.array((1.0, 0.0, 0.0, 0.0))
            if orientation is None
            else np.asarray(orientation, float)
        )
        self.v = np.zeros(3)
        self.w = np.zeros(3)
        self.mass, self.inertia = mass, inertia
        self.force_field = force_field
        self.objects = dict(objects or {})
        self.frame_shape = frame_shape
        self.t = 0.0
        self.steps = 0
        self.renders = 0
        self.stiffness = np.array((1500.0, 1500.0, 1500.0, 100.0, 100.0, 100.0))
        self.damping: np.ndarray | None = None
        self._setpoint = (self.x.copy(), self.q.copy(), np.zeros(6))
        self._f_ext = np.zeros(3)

    @property
    def control_period(self) -> float:
        return self._dt

    def time(self) -> float:
        return self.t

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x.copy(), self.q.copy()

    def tcp_twist(self) -> np.ndarray:
        return np.concatenate((self.v, self.w))

    def wrench(self) -> np.ndarray:
        return np.concatenate((self._f_ext, np.zeros(3)))

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        try:
            pos, quat = self.objects[name]
        except KeyError:
            raise KeyError(f"no object {name!r}; objects: {sorted(self.objects)}") from None
        return np.asarray(pos, float).copy(), np.asarray(quat, float).copy()

    def set_gains(self, stiffness: np.ndarray, damping: np.ndarray | None = None) -> None:
        self.stiffness = np.asarray(stiffness, float)
        self.damping = None if damping is None else np.asarray(damping, float)

    def command(
        self, position: np.ndarray, orientation: np.ndarray, twist: np.ndarray | None = None
    ) -> None:
        position, orientation = np.asarray(position, float), np.asarray(orientation, float)
        if position.shape != (3,) or orientation.shape != (4,):
            raise ValueError("setpoint needs position (3,) and quaternion xyzw (4,)")
        twist = np.zeros(6) if twist is None else np.asarray(twist, float)
        self._setpoint = (position, orientation / np.linalg.norm(orientation), twist)

    def step(self) -> None:
        x_d, q_d, twist_d = self._setpoint
        k = self.stiffness
        inertia = np.array((self.mass,) * 3 + (self.inertia,) * 3)
        d = 2.0 * np.sqrt(k * inertia) if self.damping is None else self.damping
        self._f_ext = (
            np.zeros(3)
            if self.force_field is None
            else np.asarray(self.force_field(self.t, self.x), float)
        )
        force = k[:3] * (x_d - self.x) + d[:3] * (twist_d[:3] - self.v) + self._f_ext
        torque = k[3:] * quat_error(q_d, self.q) + d[3:] * (twist_d[3:] - self.w)
        self.v = self.v + self._dt * force / self.mass
        self.w = self.w + self._dt * torque / self.inertia
        self.x = self.x + self._dt * self.v
        self.q = quat_multiply(quat_from_rotvec(self.w * self._dt), self.q)
        self.q /= np.linalg.norm(self.q)
        self.t += self._dt
        self.steps += 1

    def render(self) -> np.ndarray:
        """A synthetic frame whose brightness encodes the TCP height (for tests)."""
        self.renders += 1
        level = int(np.clip(self.x[2] * 255.0, 0, 255))
        return np.full(self.frame_shape, level, dtype=np.uint8)
