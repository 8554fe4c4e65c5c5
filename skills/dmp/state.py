r"""A DMP's run state: what a reset fixes and what integration advances.

The state is integrated in the DMP's frame ``F``, whose base-frame pose ``(p_F, q_F)`` the reset
fixes (``R_F`` its rotation matrix); outputs are mapped to the base frame::

    p = p_F + R_F y,   q = q_F * q_y,   v = R_F z / tau,   omega = R_F eta / tau

with ``y`` (m) and ``q_y`` the pose in ``F``, ``z = tau dy/dt`` (m) and ``eta = tau omega_F``
(rad) the scaled velocities, ``s`` the phase and ``t`` (s) the time integrated since the reset.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skills.dmp.validation import Pose
from skills.quaternion import pose_compose, quat_error, quat_multiply, quat_to_matrix

__all__ = ["DMPState", "Execution"]


@dataclass(frozen=True, eq=False)
class Execution:
    """What a reset fixes for one execution.

    Attributes:
        frame: Base-frame pose ``(p_F (3,) m, q_F (4,) xyzw)`` of the frame ``F``.
        goal: Goal ``(g (3,) m, q_g (4,))`` in ``F``.
        tau: Duration scale, s.
        frame_matrix: ``R_F`` (3, 3), derived: a matrix product is cheaper than a quaternion
            rotation on every output.
    """

    frame: Pose
    goal: Pose
    tau: float
    frame_matrix: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "frame_matrix", quat_to_matrix(self.frame[1]))


@dataclass(eq=False)
class DMPState:
    """The integrated state of one execution, frame ``F`` (see the module docstring).

    Attributes:
        execution: The frame, goal and ``tau`` the reset fixed.
        y: Position (3,), m.
        z: Scaled linear velocity ``tau dy/dt`` (3,), m.
        q: Orientation (4,), xyzw.
        eta: Scaled angular velocity ``tau omega`` (3,), rad.
        s: Phase, from 1 towards 0.
        t: Seconds integrated since the reset.
    """

    execution: Execution
    y: np.ndarray
    z: np.ndarray
    q: np.ndarray
    eta: np.ndarray
    s: float
    t: float

    def output(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """Position (3,) m, quaternion (4,), linear (3,) m/s and angular (3,) rad/s velocity,
        all base frame, and the phase ``s``."""
        ex = self.execution
        p_f, q_f = ex.frame
        rot = ex.frame_matrix
        p = p_f + rot @ self.y
        q = quat_multiply(q_f, self.q)
        return p, q, rot @ self.z / ex.tau, rot @ self.eta / ex.tau, float(self.s)

    def goal_pose(self) -> Pose:
        """The execution's goal, base frame."""
        return pose_compose(*self.execution.frame, *self.execution.goal)

    def converged(self, goal_tolerance: float, rotation_tolerance: float) -> bool:
        """Pose within the tolerances of the goal (m, rad), velocities ``z / tau`` and
        ``eta / tau`` within the same numbers per second (m/s, rad/s)."""
        g, q_g = self.execution.goal
        tau = self.execution.tau
        return bool(
            np.linalg.norm(g - self.y) <= goal_tolerance
            and np.linalg.norm(self.z) / tau <= goal_tolerance
            and np.linalg.norm(quat_error(q_g, self.q)) <= rotation_tolerance
            and np.linalg.norm(self.eta) / tau <= rotation_tolerance
        )
