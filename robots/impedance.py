"""Cartesian impedance control of the Panda's TCP.

Control law (base frame, per control step)::

    e      = [x_d - x ;  log(q_d * q^-1)]                      pose error (m, rad)
    F      = K e + D (V_d - V) + Lambda a_d                     task wrench (N, Nm)
    tau    = J^T F + N (K_n (q_0 - q) - D_n dq) + g(q) + C(q, dq) dq

``J`` is the geometric TCP Jacobian, ``Lambda = (J M^-1 J^T)^-1`` the task-space inertia,
``N = I - J^T (M^-1 J^T Lambda)^T`` the dynamically consistent null-space projector that keeps
the posture term from pushing on the TCP (``J``, ``M^-1 J^T`` and ``Lambda`` are refreshed
every ``inertia_update_steps`` control steps: at 1 kHz they change by well under 1 % in 5 ms,
and they cost most of the step; the pose error, twist and g + C dq are fresh every step), and
``a_d`` the setpoint's acceleration (finite difference of the commanded twist, when
feed-forward is on). Damping is ``D_i = 2 zeta sqrt(K_i Lambda_ii)``: critically damped per
axis for ``zeta = 1``. The orientation error uses quaternions (never Euler-angle differences),
so it is smooth through every attitude.
"""

from __future__ import annotations

import math

import numpy as np

from robots.config import ControllerConfig
from robots.panda import ARM_DOF, Panda

_LAMBDA_REGULARISATION = 1e-6 * np.eye(6)  # keeps Lambda finite at singular configurations


def orientation_error(q_desired: np.ndarray, q_actual: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) in the base frame that turns ``q_actual`` into ``q_desired``.

    Both quaternions are xyzw. The error quaternion ``q_d * q^-1`` is flipped onto the
    positive-w hemisphere so the shorter rotation is taken.
    """
    q_desired = np.asarray(q_desired, dtype=float).tolist()
    return np.array(_orientation_error(q_desired, np.asarray(q_actual, dtype=float).tolist()))


def _orientation_error(q_desired: list[float], q_actual: list[float]) -> tuple[float, float, float]:
    """:func:`orientation_error` on plain floats: this runs every control step and small numpy
    arrays would cost ten times more."""
    x1, y1, z1, w1 = q_desired
    x2, y2, z2, w2 = q_actual
    x2, y2, z2 = -x2, -y2, -z2
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    vx = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    vy = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    vz = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    if w < 0.0:
        w, vx, vy, vz = -w, -vx, -vy, -vz
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    # 2 atan2(s, w) / s -> 2 as s -> 0 (small-angle limit)
    scale = 2.0 if s < 1e-12 else 2.0 * math.atan2(s, w) / s
    return scale * vx, scale * vy, scale * vz


class CartesianImpedanceController:
    """Computes arm torques that make the TCP behave like a spring-damper about a setpoint.

    Args:
        panda: The arm (for kinematics and dynamics queries).
        config: Gains and null-space settings.
        control_period: Seconds between two calls of :meth:`torques` (for the feed-forward).
    """

    def __init__(self, panda: Panda, config: ControllerConfig, control_period: float):
        self.panda = panda
        self.config = config
        self.dt = control_period
        self.stiffness = config.stiffness_array()
        self.damping: np.ndarray | None = None  # None: critical damping from Lambda each step
        self.q_posture = np.asarray(panda.config.initial_q, dtype=float)
        self._prev_twist_d: np.ndarray | None = None
        self._steps_since_inertia = 0
        self._jac = np.zeros((6, ARM_DOF))
        self._m_inv_jt = np.zeros((ARM_DOF, 6))
        self._lam = np.eye(6)
        self._critical_damping = np.zeros(6)

    def set_gains(self, stiffness: np.ndarray, damping: np.ndarray | None = None) -> None:
        """Per-axis stiffness (6,) N/m, Nm/rad; damping (6,) or None for critical damping."""
        stiffness = np.asarray(stiffness, dtype=float)
        if stiffness.shape != (6,) or np.any(stiffness < 0) or not np.all(np.isfinite(stiffness)):
            raise ValueError(f"stiffness must be 6 finite values >= 0, got {stiffness!r}")
        self.stiffness = stiffness
        self._steps_since_inertia = 0  # recompute the critical damping for the new stiffness
        if damping is not None:
            damping = np.asarray(damping, dtype=float)
            if damping.shape != (6,) or np.any(damping < 0):
                raise ValueError(f"damping must be 6 values >= 0, got {damping!r}")
        self.damping = damping

    def reset(self) -> None:
        """Forget the previous setpoint (no feed-forward spike after a jump)."""
        self._prev_twist_d = None
        self._steps_since_inertia = 0

    def torques(
        self,
        q_all: np.ndarray,
        dq_all: np.ndarray,
        pose: tuple[np.ndarray, np.ndarray],
        twist: np.ndarray,
        pose_d: tuple[np.ndarray, np.ndarray],
        twist_d: np.ndarray,
    ) -> np.ndarray:
        """Arm torques (7,) in Nm for the current state and the Cartesian setpoint."""
        panda = self.panda
        if self._steps_since_inertia % self.config.inertia_update_steps == 0:
            self._jac = jac = panda.jacobian(q_all)
            self._m_inv_jt = np.linalg.solve(panda.mass_matrix(q_all), jac.T)  # M^-1 J^T
            self._lam = np.linalg.inv(jac @ self._m_inv_jt + _LAMBDA_REGULARISATION)
            self._critical_damping = (
                2.0 * self.config.damping_ratio * np.sqrt(self.stiffness * np.diag(self._lam))
            )
        self._steps_since_inertia += 1
        jac, m_inv_jt, lam = self._jac, self._m_inv_jt, self._lam

        # The pose error on floats, then one array: cheaper than slices of a numpy 6-vector.
        xd, yd, zd = pose_d[0].tolist()
        x, y, z = pose[0].tolist()
        error = np.array(
            (xd - x, yd - y, zd - z, *_orientation_error(pose_d[1].tolist(), pose[1].tolist()))
        )
        damping = self._critical_damping if self.damping is None else self.damping
        wrench = self.stiffness * error + damping * (twist_d - twist)
        if self.config.feedforward and self._prev_twist_d is not None:
            wrench += lam @ ((twist_d - self._prev_twist_d) / self.dt)
        self._prev_twist_d = twist_d

        # Null-space posture torque p projected with N = I - J^T Lambda J M^-1, written as
        # N p = p - J^T (Lambda (M^-1 J^T)^T p) so that no 7x7 projector is formed.
        q, dq = q_all[:ARM_DOF], dq_all[:ARM_DOF]
        posture = self.config.nullspace_stiffness * (self.q_posture - q)
        posture -= self.config.nullspace_damping * dq
        wrench -= lam @ (m_inv_jt.T @ posture)
        return jac.T @ wrench + posture + panda.bias_torques(q_all, dq_all)
