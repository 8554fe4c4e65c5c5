"""Jerk-limited Cartesian motions for the supervisor (halt, move-to), generated online by ruckig.

State vector (6-D, base frame): ``x = [p (3, m), r (3, rad)]`` with ``r`` the rotation vector of
the orientation *relative to the orientation at construction* ``q0``, applied on the left::

    q(t) = exp_rotvec(r(t)) * q0,          r(0) = 0

so ``r`` is expressed in the base frame. The base-frame angular velocity is
``omega = J_l(r) dr/dt`` with the SO(3) left Jacobian
``J_l(r) = I + (1 - cos th)/th^2 [r]x + (th - sin th)/th^3 [r]x^2``, ``th = |r|``. At ``r = 0``,
``J_l = I`` and ``d omega/dt = d^2 r/dt^2`` exactly, so the robot's current twist and
acceleration are the initial ruckig state without approximation.

Limits are per axis (ruckig limits each degree of freedom): ``|dp_i/dt| <= v_lin``,
``|d^2 p_i/dt^2| <= a_lin``, ``|d^3 p_i/dt^3| <= j_lin``, and likewise for ``r`` with the angular
limits. Phase synchronisation is requested, so a motion whose start velocity and acceleration
are parallel to the remaining displacement (e.g. a halt from a constant-velocity motion, a move
from rest) is a straight line in 6-D; ruckig falls back to time synchronisation otherwise.

Ruckig 0.19.4 (community) notes honoured here: no intermediate waypoints (they need the cloud
service); input lists are always assigned whole (element assignment is silently ignored);
halting uses ``ControlInterface.Velocity`` with ``target_velocity = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import ruckig

from skills.quaternion import check_quaternion, quat_error, quat_from_rotvec, quat_multiply

__all__ = [
    "Halt",
    "MotionError",
    "MotionLimits",
    "MotionState",
    "MotionTarget",
    "MoveTo",
    "left_jacobian",
]


# Below this a rate or a remaining displacement is rounding, not motion (1e-10 m is a tenth of
# a nanometre): ruckig 0.19 fails on such a state (a velocity of 2e-16 rad/s away from a target
# 7e-17 rad off, "error in step 2"), met when a retreat ends where a hold already stands.
_ROUNDING = 1e-10


def _without_rounding(x: np.ndarray) -> np.ndarray:
    return np.where(np.abs(x) < _ROUNDING, 0.0, x)


class MotionError(RuntimeError):
    """Ruckig could not compute or continue a trajectory."""


@dataclass(frozen=True)
class MotionLimits:
    """Per-axis kinematic limits, all finite and > 0.

    Attributes:
        max_linear_velocity: m/s.
        max_linear_acceleration: m/s^2.
        max_linear_jerk: m/s^3.
        max_angular_velocity: rad/s (rate of the rotation vector components).
        max_angular_acceleration: rad/s^2.
        max_angular_jerk: rad/s^3.
    """

    max_linear_velocity: float = 0.5
    max_linear_acceleration: float = 3.0
    max_linear_jerk: float = 30.0
    max_angular_velocity: float = 1.5
    max_angular_acceleration: float = 6.0
    max_angular_jerk: float = 60.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                ok = float(value) > 0.0 and np.isfinite(float(value))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ValueError(
                    f"MotionLimits.{f.name} must be a finite number > 0, got {value!r}"
                )
            object.__setattr__(self, f.name, float(value))

    def as_vectors(self) -> tuple[list[float], list[float], list[float]]:
        """Velocity, acceleration and jerk limits as 6-element lists [linear x3, angular x3]."""
        return (
            [self.max_linear_velocity] * 3 + [self.max_angular_velocity] * 3,
            [self.max_linear_acceleration] * 3 + [self.max_angular_acceleration] * 3,
            [self.max_linear_jerk] * 3 + [self.max_angular_jerk] * 3,
        )


@dataclass(frozen=True, eq=False)
class MotionState:
    """Where a motion starts: the TCP's pose, twist and acceleration, base frame.

    Checked by the motion that starts from it (shapes, finite values, a unit quaternion).

    Attributes:
        position: (3,), m.
        quaternion: (4,), xyzw.
        linear_velocity: (3,), m/s; zero if None.
        angular_velocity: (3,), rad/s; zero if None.
        linear_acceleration: (3,), m/s^2; zero if None.
        angular_acceleration: (3,), rad/s^2; zero if None.
    """

    position: np.ndarray
    quaternion: np.ndarray
    linear_velocity: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None
    linear_acceleration: np.ndarray | None = None
    angular_acceleration: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class MotionTarget:
    """Where a :class:`MoveTo` ends: a pose, and the twist it passes it at, base frame.

    Attributes:
        position: (3,), m.
        quaternion: (4,), xyzw.
        linear_velocity: (3,), m/s; at rest if None.
        angular_velocity: (3,), rad/s; at rest if None.
    """

    position: np.ndarray
    quaternion: np.ndarray
    linear_velocity: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None


def _vec3(x: np.ndarray | None, name: str) -> np.ndarray:
    if x is None:
        return np.zeros(3)
    x = np.asarray(x, dtype=float)
    if x.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf")
    return x


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def left_jacobian(r: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobian: ``omega_base = J_l(r) dr/dt`` for ``R = Exp(r) R0``."""
    th = float(np.linalg.norm(r))
    k = _skew(r)
    if th < 1e-6:
        return np.eye(3) + 0.5 * k + k @ k / 6.0
    return np.eye(3) + (1.0 - np.cos(th)) / th**2 * k + (th - np.sin(th)) / th**3 * (k @ k)


class _CartesianMotion:
    """Shared online ruckig loop over ``x = [p, r]``; subclasses set the target."""

    def __init__(self, start: MotionState, limits: MotionLimits, dt: float) -> None:
        if not isinstance(limits, MotionLimits):
            raise ValueError(f"limits must be a MotionLimits, got {type(limits).__name__}")
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise ValueError(f"dt must be a number of seconds, got {dt!r}") from None
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be finite and > 0 (s), got {dt}")
        p0 = _vec3(start.position, "position")
        q0 = np.asarray(start.quaternion, dtype=float)
        if q0.shape != (4,):
            raise ValueError(f"quaternion must have shape (4,) xyzw, got {q0.shape}")
        self._q0 = check_quaternion(q0, "quaternion") / np.linalg.norm(q0)
        self.limits = limits
        self.dt = dt
        self._x = np.concatenate([p0, np.zeros(3)])
        self._dx = _without_rounding(
            np.concatenate(
                [
                    _vec3(start.linear_velocity, "linear_velocity"),
                    _vec3(start.angular_velocity, "angular_velocity"),
                ]
            )
        )
        self._ddx = _without_rounding(
            np.concatenate(
                [
                    _vec3(start.linear_acceleration, "linear_acceleration"),
                    _vec3(start.angular_acceleration, "angular_acceleration"),
                ]
            )
        )
        self._otg = ruckig.Ruckig(6, dt)
        self._inp = ruckig.InputParameter(6)
        self._out = ruckig.OutputParameter(6)
        inp = self._inp
        inp.current_position = self._x.tolist()
        inp.current_velocity = self._dx.tolist()
        inp.current_acceleration = self._ddx.tolist()
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits.as_vectors()
        inp.synchronization = ruckig.Synchronization.Phase
        self._configure(inp)
        trajectory = ruckig.Trajectory(6)
        self._check(self._call(self._otg.calculate, inp, trajectory))
        self.duration = float(trajectory.duration)
        self.time = 0.0
        self.finished = False

    def _configure(self, inp: ruckig.InputParameter) -> None:
        raise NotImplementedError

    def _call(self, fn, *args) -> ruckig.Result:
        try:
            return fn(*args)
        except (RuntimeError, ruckig.RuckigError) as err:  # invalid or degenerate input
            raise MotionError(f"{type(self).__name__}: ruckig rejected the input: {err}") from err

    def _check(self, result: ruckig.Result) -> None:
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise MotionError(
                f"{type(self).__name__}: ruckig returned {result.name} from position "
                f"{self._x.tolist()}, velocity {self._dx.tolist()}, "
                f"acceleration {self._ddx.tolist()}"
            )

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """Advance one control period ``dt``; after the end, hold the final state.

        Returns:
            position (3,) m, quaternion (4,) xyzw, linear velocity (3,) m/s, angular velocity
            (3,) rad/s (base frame), and whether the motion has finished.
        """
        if self.finished:
            self._dx = np.zeros(6)
            self._ddx = np.zeros(6)
        else:
            result = self._call(self._otg.update, self._inp, self._out)
            self._check(result)
            self._x = np.array(self._out.new_position)
            self._dx = np.array(self._out.new_velocity)
            self._ddx = np.array(self._out.new_acceleration)
            self._out.pass_to_input(self._inp)
            self.finished = result == ruckig.Result.Finished
        self.time += self.dt
        return (*self.pose(), *self.twist(), self.finished)

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Current position (3,) and quaternion (4,), base frame."""
        return self._x[:3].copy(), quat_multiply(quat_from_rotvec(self._x[3:]), self._q0)

    def twist(self) -> tuple[np.ndarray, np.ndarray]:
        """Current linear (m/s) and angular (rad/s) velocity, base frame."""
        return self._dx[:3].copy(), left_jacobian(self._x[3:]) @ self._dx[3:]

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw 6-D ruckig state ``(x, dx/dt, d^2x/dt^2)``, ``x = [p, r]`` (see module doc)."""
        return self._x.copy(), self._dx.copy(), self._ddx.copy()


class Halt(_CartesianMotion):
    """Jerk-limited stop from the current state to rest, then hold (velocity interface).

    Args:
        start: Current TCP pose, twist (m/s, rad/s; zero if None) and accelerations (zero if
            None), base frame.
        limits: Per-axis limits; the defaults if None.
        dt: Control period (s) of :meth:`step`.

    Raises:
        ValueError: On bad shapes, NaN, non-unit quaternion, bad dt or limits.
        MotionError: If ruckig fails.
    """

    def __init__(
        self, start: MotionState, limits: MotionLimits | None = None, dt: float = 1e-3
    ) -> None:
        super().__init__(start, MotionLimits() if limits is None else limits, dt)

    def _configure(self, inp: ruckig.InputParameter) -> None:
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.target_velocity = [0.0] * 6
        inp.target_acceleration = [0.0] * 6


class MoveTo(_CartesianMotion):
    """Jerk-limited motion from the current state to a target pose (position interface), at
    rest there or, with a target twist, passing through it at that twist.

    The target rotation vector is ``r_goal = 2 log(q_target * conj(q0))`` (shorter way), base
    frame; the rotation path is a straight line in ``r`` when phase synchronisation applies.
    A target angular velocity ``omega_t`` becomes ``dr/dt = J_l(r_goal)^-1 omega_t`` (module
    doc). The motion ends when it reaches the target; with a target twist it ends moving, so
    that a caller can hand the motion on (a resumed DMP that starts with that twist), and
    :meth:`step` after the end reports the target pose at rest.

    Args:
        start: Current TCP pose, twist (m/s, rad/s; zero if None) and accelerations (zero if
            None), base frame.
        target: Target pose, and the twist at it (m/s, rad/s; rest if None), base frame;
            each twist component within the limits.
        limits: Per-axis limits; the defaults if None.
        dt: Control period (s) of :meth:`step`.

    Raises:
        ValueError: On bad shapes, NaN, non-unit quaternions, bad dt or limits, a target twist
            beyond the limits.
        MotionError: If ruckig fails.
    """

    def __init__(
        self,
        start: MotionState,
        target: MotionTarget,
        limits: MotionLimits | None = None,
        dt: float = 1e-3,
    ) -> None:
        q_t = np.asarray(target.quaternion, dtype=float)
        if q_t.shape != (4,):
            raise ValueError(f"target_quaternion must have shape (4,) xyzw, got {q_t.shape}")
        self.target_position = _vec3(target.position, "target_position")
        self.target_quaternion = check_quaternion(q_t, "target_quaternion") / np.linalg.norm(q_t)
        q0 = np.asarray(start.quaternion, dtype=float)
        if q0.shape == (4,) and np.all(np.isfinite(q0)) and np.linalg.norm(q0) > 0.0:
            self._r_goal = quat_error(self.target_quaternion, q0 / np.linalg.norm(q0))
        else:
            self._r_goal = np.zeros(3)  # the base class reports the bad quaternion
        v_t = _vec3(target.linear_velocity, "target_linear_velocity")
        w_t = _vec3(target.angular_velocity, "target_angular_velocity")
        self._dx_goal = _without_rounding(
            np.concatenate([v_t, np.linalg.solve(left_jacobian(self._r_goal), w_t)])
        )
        limits = MotionLimits() if limits is None else limits
        if isinstance(limits, MotionLimits):
            v_max = np.array(limits.as_vectors()[0])
            if np.any(np.abs(self._dx_goal) > v_max):
                raise ValueError(
                    f"target twist {self._dx_goal.round(4).tolist()} (m/s, rad/s of the rotation "
                    f"vector) exceeds the velocity limits {v_max.tolist()}; raise the limits or "
                    "arrive slower"
                )
        super().__init__(start, limits, dt)

    def _configure(self, inp: ruckig.InputParameter) -> None:
        inp.control_interface = ruckig.ControlInterface.Position
        target = np.concatenate([self.target_position, self._r_goal])
        # A target a rounding error away is the current position (see _ROUNDING).
        target = self._x + _without_rounding(target - self._x)
        inp.target_position = target.tolist()
        inp.target_velocity = self._dx_goal.tolist()
        inp.target_acceleration = [0.0] * 6
