"""The external force on the tool estimated from the arm's joint torques: a second reading of
what the wrist sensor measures, from sensors that a wrist fault does not touch.

A Panda estimates its external wrench from its joint torque sensors and its dynamic model
(libfranka's ``O_F_ext_hat_K``). The simulated arm does it from the physics: over the last
control period of length ``T`` the arm was commanded ``tau`` (held over the period) and its
joint velocities went from ``dq0`` to ``dq1``, so the torques the world exerted on it are

    tau_ext = M(q0) (dq1 - dq0) / T + c(q0, dq0) + g(q0) - tau        (7,), Nm

(PyBullet's inverse dynamics gives the first three terms in one call), and the wrench at the
TCP that explains them is the least-squares one, ``w = pinv(J^T) tau_ext = (J J^T)^-1 J
tau_ext`` with ``J`` the TCP's geometric Jacobian (6, 7) in the base frame. Only the force
``w[:3]`` is used: a force is the same about any point, so it compares with the wrist's force
directly, once the wrist's own error is added: it reads the inertial force ``-m a`` of the
hand and fingers beyond it, which the arm's model holds as its own (up to 3 N in a quick
retreat here). The estimate sees every force on the arm below the wrist too; the tasks here touch
the world only with the tool.

In simulation the estimate is exact up to the integrator: on the development episodes of both
tasks it followed the wrist's noisy low-passed reading within 0.1 N on average, with gaps of
up to 11 N for a tick or two where a contact came and went within a control period (the
wrist's low-pass smooths it, this estimate does not). A real Panda's estimate errs by a
few newtons that change with the posture (franka_ros issue 404: 1.4-1.7 N at rest) and with
joint friction while moving.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from robots.panda import ARM_DOF, Panda


def external_force(
    panda: Panda,
    start: tuple[list[float], list[float]],
    dq_now: list[float],
    period: float,
    tool_mass: float = 0.0,
) -> np.ndarray:
    """The external force on the tool (3,), N, base frame, over the control period that began
    in joint state ``start`` (positions, velocities of every DoF) and ended with velocities
    ``dq_now``, under the torques the arm sent last (see the module docstring).

    ``tool_mass`` (kg): a mass beyond the wrist whose inertial force the wrist reads and
    does not compensate (its hand and fingers); the estimate then reads as the wrist does,
    ``f - m a`` with ``a = J_v (dq1 - dq0) / T`` the TCP's acceleration."""
    q0, dq0 = start
    acceleration = [(b - a) / period for a, b in zip(dq0, dq_now, strict=True)]
    tau = pb.calculateInverseDynamics(
        panda.body_id, q0, dq0, acceleration, physicsClientId=panda.client
    )
    tau_ext = np.subtract(tau[:ARM_DOF], panda.last_torque)
    jac = panda.jacobian(q0)
    force = np.linalg.solve(jac @ jac.T, jac @ tau_ext)[:3]
    if tool_mass:
        force -= tool_mass * (jac[:3] @ acceleration[:ARM_DOF])
    return force
