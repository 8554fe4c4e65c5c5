"""Panda kinematics with pytorch-kinematics: batched forward kinematics, Jacobians and IK.

Built from the same URDF as the simulated arm. Use it where batching pays (demonstrations,
workspace checks, inverse kinematics for retreat targets); the per-step controller uses
PyBullet's Jacobian (~6 us against ~0.3 ms here for one call). Tests check that both agree.

This module is the one place where quaternions change convention: pytorch-kinematics uses
``(w, x, y, z)``, the rest of the project ``(x, y, z, w)``.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass

import numpy as np
import pytorch_kinematics as pk
import torch

from robots.panda import resolve_urdf

PANDA_Q_LOWER = np.array((-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973))
PANDA_Q_UPPER = np.array((2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973))


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.concatenate((q[..., 1:], q[..., :1]), axis=-1)


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    return np.concatenate((q[..., 3:], q[..., :3]), axis=-1)


@dataclass(frozen=True)
class IKResult:
    """Joint solution (7,) and its residual pose error (m, rad); ``success`` if within tol."""

    q: np.ndarray
    position_error: float
    orientation_error: float
    success: bool


class PandaKinematics:
    """Serial chain from the robot base to a TCP link, in float64 on the CPU.

    Args:
        urdf: Path to the URDF: absolute, or under ``robots/assets`` or ``pybullet_data``.
        tcp_link: Name of the end link.
    """

    def __init__(self, urdf: str = "franka_panda/panda.urdf", tcp_link: str = "panda_grasptarget"):
        with open(resolve_urdf(urdf), "rb") as f:
            text = f.read()
        # The URDF parser reports tags it ignores (collision materials, contact) on stdout and
        # stderr; they are harmless for kinematics, so keep them out of the user's terminal.
        sink = io.StringIO()
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            chain = pk.build_serial_chain_from_urdf(text, tcp_link)
        self.chain = chain.to(dtype=torch.float64)
        self.joint_names = self.chain.get_joint_parameter_names()

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (..., 3) m and quaternion (..., 4) xyzw for joints q (..., 7)."""
        q = np.asarray(q, dtype=float)
        tf = self.chain.forward_kinematics(torch.as_tensor(q.reshape(-1, 7)))
        m = tf.get_matrix().numpy()
        quat = wxyz_to_xyzw(pk.matrix_to_quaternion(torch.as_tensor(m[:, :3, :3])).numpy())
        batch = q.shape[:-1]
        return m[:, :3, 3].reshape(*batch, 3), quat.reshape(*batch, 4)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (..., 6, 7) in the base frame, rows [v; w]."""
        q = np.asarray(q, dtype=float)
        jac = self.chain.jacobian(torch.as_tensor(q.reshape(-1, 7))).numpy()
        return jac.reshape(*q.shape[:-1], 6, 7)

    def inverse(
        self,
        position: np.ndarray,
        orientation: np.ndarray,
        q_seed: np.ndarray,
        restarts: int = 8,
        iterations: int = 200,
        tol_position: float = 1e-4,
        tol_orientation: float = 1e-3,
        rng: np.random.Generator | None = None,
    ) -> IKResult:
        """Damped least-squares IK for a TCP pose, batched over random restarts near the seed.

        Iterates ``dq = J^T (J J^T + lambda^2 I)^-1 e`` with ``e`` the pose error (position in
        m, rotation vector in rad, base frame) within the joint limits; returns the solution
        closest to ``q_seed`` among those that converged (else the best one found).
        """
        rng = rng or np.random.default_rng(0)
        seeds = np.repeat(np.asarray(q_seed, float)[None], restarts, axis=0)
        seeds[1:] += rng.normal(0.0, 0.3, (restarts - 1, 7))
        q = torch.as_tensor(np.clip(seeds, PANDA_Q_LOWER, PANDA_Q_UPPER))
        target_p = torch.as_tensor(np.asarray(position, float))
        target_r = torch.as_tensor(_rotation_matrix(np.asarray(orientation, float)))
        lower, upper = torch.as_tensor(PANDA_Q_LOWER), torch.as_tensor(PANDA_Q_UPPER)
        damping = 1e-2
        for _ in range(iterations):
            tf = self.chain.forward_kinematics(q).get_matrix()
            err = torch.cat((target_p - tf[:, :3, 3], _rotation_error(target_r, tf[:, :3, :3])), 1)
            jac = self.chain.jacobian(q)
            jjt = jac @ jac.transpose(1, 2) + damping**2 * torch.eye(6, dtype=q.dtype)
            q = torch.clamp(
                q + (jac.transpose(1, 2) @ torch.linalg.solve(jjt, err[..., None])).squeeze(-1),
                lower,
                upper,
            )
        tf = self.chain.forward_kinematics(q).get_matrix()
        pos_err = torch.linalg.norm(target_p - tf[:, :3, 3], dim=1).numpy()
        rot_err = torch.linalg.norm(_rotation_error(target_r, tf[:, :3, :3]), dim=1).numpy()
        ok = (pos_err < tol_position) & (rot_err < tol_orientation)
        q_np = q.numpy()
        if ok.any():
            dist = np.where(ok, np.linalg.norm(q_np - q_seed, axis=1), np.inf)
        else:
            dist = pos_err + 0.1 * rot_err
        best = int(np.argmin(dist))
        return IKResult(q_np[best], float(pos_err[best]), float(rot_err[best]), bool(ok[best]))


def _rotation_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    return pk.quaternion_to_matrix(torch.as_tensor(xyzw_to_wxyz(q_xyzw))).numpy()


def _rotation_error(target: torch.Tensor, actual: torch.Tensor) -> torch.Tensor:
    """Rotation vector (B, 3), base frame, of ``target @ actual^T``."""
    rel = target @ actual.transpose(-1, -2)
    return pk.matrix_to_axis_angle(rel)
