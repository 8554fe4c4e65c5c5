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

try:  # numpy's private LAPACK gufuncs (numpy >= 2); the public wrappers otherwise
    from numpy.linalg import _linalg, _umath_linalg
except ImportError:  # pragma: no cover - numpy 1.x, which pyproject still allows
    _linalg = _umath_linalg = None

from robots.config import ControllerConfig
from robots.panda import ARM_DOF, Panda, _floats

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


def _solve_and_invert(m: np.ndarray, jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M^-1 J^T`` and ``Lambda = (J M^-1 J^T + eps I)^-1`` from numpy's own LAPACK kernels.

    The same gufuncs that ``np.linalg.solve`` and ``np.linalg.inv`` call, so the results are
    bit for bit theirs, under the same error state (a singular matrix raises ``LinAlgError``):
    the two wrappers' argument checks cost about 9 us of the 13 us, every few control steps.
    """
    if _umath_linalg is None:
        m_inv_jt = np.linalg.solve(m, jac.T)
        return m_inv_jt, np.linalg.inv(jac @ m_inv_jt + _LAMBDA_REGULARISATION)
    with np.errstate(
        call=_linalg._raise_linalgerror_singular,
        invalid="call",
        over="ignore",
        divide="ignore",
        under="ignore",
    ):
        m_inv_jt = _umath_linalg.solve(m, jac.T, signature="dd->d")
        lam = _umath_linalg.inv(jac @ m_inv_jt + _LAMBDA_REGULARISATION, signature="d->d")
    return m_inv_jt, lam


class CartesianImpedanceController:
    """Computes arm torques that make the TCP behave like a spring-damper about a setpoint.

    The per-step arithmetic runs on Python floats, element by element in the order the numpy
    expressions in the comments would take (so the torques are bit for bit theirs); only the
    matrix products stay numpy calls. For 6- and 7-vectors a numpy call costs ten times a float
    operation.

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
        self._prev_twist_d: list[float] | None = None
        self._steps_since_inertia = 0
        self._jac = np.zeros((6, ARM_DOF))
        self._m_inv_jt = np.zeros((ARM_DOF, 6))
        self._lam = np.eye(6)
        self._critical_damping = [0.0] * 6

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
        q_all: np.ndarray | list[float],
        dq_all: np.ndarray | list[float],
        pose: tuple[np.ndarray, np.ndarray],
        twist: np.ndarray | list[float],
        pose_d: tuple[np.ndarray, np.ndarray],
        twist_d: np.ndarray | list[float],
    ) -> np.ndarray:
        """Arm torques (7,) in Nm for the current state and the Cartesian setpoint.

        Every argument may be an array or a list or tuple of floats (which saves a conversion).
        """
        return np.array(self.torque_list(q_all, dq_all, pose, twist, pose_d, twist_d))

    def torque_list(
        self,
        q_all: np.ndarray | list[float],
        dq_all: np.ndarray | list[float],
        pose: tuple[np.ndarray, np.ndarray] | tuple[list[float], list[float]],
        twist: np.ndarray | list[float],
        pose_d: tuple[np.ndarray, np.ndarray] | tuple[list[float], list[float]],
        twist_d: np.ndarray | list[float],
    ) -> list[float]:
        """:meth:`torques` as a list of 7 floats (what PyBullet takes)."""
        q_all, dq_all = _floats(q_all), _floats(dq_all)
        if self._steps_since_inertia % self.config.inertia_update_steps == 0:
            self._update_inertia(q_all)
        self._steps_since_inertia += 1
        posture = self._posture_torque(q_all, dq_all)
        wrench = self._task_wrench(pose, _floats(twist), pose_d, _floats(twist_d))
        # Null-space posture torque p projected with N = I - J^T Lambda J M^-1, written as
        # N p = p - J^T (Lambda (M^-1 J^T)^T p) so that no 7x7 projector is formed.
        ns = (self._lam @ (self._m_inv_jt.T @ np.array(posture))).tolist()
        wrench = [w - n for w, n in zip(wrench, ns, strict=True)]  # wrench -= ns
        jt_wrench = (self._jac.T @ np.array(wrench)).tolist()
        bias = self.panda.bias_torque_list(q_all, dq_all)
        # jac.T @ wrench + posture + bias
        return [(a + p) + b for a, p, b in zip(jt_wrench, posture, bias, strict=True)]

    def _update_inertia(self, q_all: list[float]) -> None:
        """Refresh J, M^-1 J^T, Lambda and the critical damping 2 zeta sqrt(K_i Lambda_ii)."""
        self._jac = jac = self.panda.jacobian(q_all)
        self._m_inv_jt, self._lam = _solve_and_invert(self.panda.mass_matrix(q_all), jac)
        two_zeta = 2.0 * self.config.damping_ratio
        diag = self._lam.diagonal().tolist()
        self._critical_damping = [
            two_zeta * math.sqrt(k * lam_ii)
            for k, lam_ii in zip(self.stiffness.tolist(), diag, strict=True)
        ]

    def _posture_torque(self, q_all: list[float], dq_all: list[float]) -> list[float]:
        """K_n (q_0 - q) - D_n dq over the arm joints (7 floats)."""
        k, d = self.config.nullspace_stiffness, self.config.nullspace_damping
        return [
            k * (q0 - q) - d * dq
            for q0, q, dq in zip(
                self.q_posture.tolist(), q_all[:ARM_DOF], dq_all[:ARM_DOF], strict=True
            )
        ]

    def _task_wrench(
        self,
        pose: tuple[np.ndarray, np.ndarray],
        twist: list[float],
        pose_d: tuple[np.ndarray, np.ndarray],
        twist_d: list[float],
    ) -> list[float]:
        """K e + D (V_d - V), plus Lambda a_d with the feed-forward (6 floats)."""
        xd, yd, zd = _floats(pose_d[0])
        x, y, z = _floats(pose[0])
        error = (xd - x, yd - y, zd - z, *_orientation_error(_floats(pose_d[1]), _floats(pose[1])))
        damping = self._critical_damping if self.damping is None else self.damping.tolist()
        wrench = [
            k * e + d * (vd - v)
            for k, e, d, vd, v in zip(
                self.stiffness.tolist(), error, damping, twist_d, twist, strict=True
            )
        ]
        if self.config.feedforward and self._prev_twist_d is not None:
            dt = self.dt
            accel = [(vd - prev) / dt for vd, prev in zip(twist_d, self._prev_twist_d, strict=True)]
            ff = (self._lam @ np.array(accel)).tolist()
            wrench = [w + f for w, f in zip(wrench, ff, strict=True)]  # wrench += Lambda a_d
        self._prev_twist_d = twist_d
        return wrench
