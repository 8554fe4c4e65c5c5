r"""Integrating a DMP's run state: canonical system with phase stopping, transformation systems.

Canonical system (phase ``s`` from 1 towards 0, Ijspeert et al. 2013 phase stopping)::

    tau ds/dt = -alpha_s s / (1 + alpha_err e)

with ``e`` the tracking error (m; an orientation error counts ``rotation_weight`` m per rad,
:func:`tracking_scalar`). Only the phase slows: the transformation systems keep their time
constant, so while the robot is held the setpoint settles near the attractor of the frozen
phase instead of running away from the robot.

Position (Ijspeert et al. 2013), in frame ``F``::

    tau dz/dt = alpha_z (beta_z (g - y) - z) + f_p(s),    tau dy/dt = z

Orientation (Ude et al. 2014), in frame ``F``, ``log(q) = (theta/2) n``::

    tau deta/dt = alpha_z (beta_z 2 log(q_g * conj(q)) - eta) + f_o(s)
    q(t + h) = exp(h / (2 tau) eta) * q(t)      (angular velocity omega = eta / tau)

with the forcing term ``f`` of :mod:`skills.dmp.parameters`, zero from the end of the
demonstrated phase on (``s <= s_end``, progress 1, see :class:`skills.dmp.CartesianDMP`). A step
of ``dt`` is ``n`` semi-implicit Euler substeps of ``h = dt / n <= max_substep`` (velocities
first, then poses), the phase multiplied by ``exp(-alpha_s h / (tau (1 + alpha_err e)))`` per
substep with ``e`` held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from skills.dmp.parameters import DMPHyperparameters
from skills.dmp.state import DMPState

__all__ = ["Substeps", "integrate", "tracking_scalar"]


def tracking_scalar(tracking_error: Any, rotation_weight: float) -> float:
    """The phase-stopping error ``e`` (m) from a scalar (m) or a (6,) error
    ``[position (m), orientation (rad)]``: ``sqrt(|e_p|^2 + (rotation_weight |e_o|)^2)``."""
    e = np.asarray(tracking_error, dtype=float)
    if not np.isfinite(e).all():
        raise ValueError("tracking_error contains NaN or inf")
    if e.shape == ():
        if e < 0.0:
            raise ValueError(f"tracking_error must be >= 0 (m), got {float(e)}")
        return float(e)
    if e.shape == (6,):
        # sqrt(v @ v) is what np.linalg.norm computes on a vector, minus its overhead;
        # np.hypot stays (math.hypot can differ in the last bit)
        e_p, e_o = e[:3], e[3:]
        e_rot = rotation_weight * math.sqrt(e_o @ e_o)
        return float(np.hypot(math.sqrt(e_p @ e_p), e_rot))
    raise ValueError(
        "tracking_error must be a scalar >= 0 (m) or a (6,) array "
        f"[position error (m), orientation error (rad)], got shape {e.shape}"
    )


@dataclass(frozen=True)
class Substeps:
    """How one step of ``dt`` s is integrated.

    Attributes:
        count: Number of substeps ``n``.
        k: Substep over the duration scale, ``h / tau`` with ``h = dt / n``.
        decay: Phase factor per substep, ``exp(-alpha_s h / (tau (1 + alpha_err e)))``.
    """

    count: int
    k: float
    decay: float

    @classmethod
    def of_step(cls, dt: float, tau: float, error: float, hyper: DMPHyperparameters) -> Substeps:
        """The substeps of a step of ``dt`` s at duration scale ``tau`` (s) and tracking error
        ``error`` (m), none longer than ``hyper.max_substep``."""
        n_sub = max(1, int(np.ceil(dt / hyper.max_substep - 1e-9)))
        h = dt / n_sub
        decay = np.exp(-hyper.alpha_s * h / (tau * (1.0 + hyper.alpha_err * error)))
        return cls(n_sub, h / tau, float(decay))


def integrate(
    state: DMPState, hyper: DMPHyperparameters, weights: np.ndarray, steps: Substeps
) -> None:
    """Advance ``state`` (its ``y``, ``z``, ``q``, ``eta``, ``s``; not ``t``) by ``steps``.

    Written on Python floats: numpy's per-call overhead on 3- and 4-vectors made this loop
    ~10x slower, and it runs every control period. Same maths as the module docstring.

    Args:
        state: The run state, updated in place.
        hyper: Gains ``alpha_z``, ``beta_z``, the basis and ``s_end``.
        weights: Forcing-term weights (n_basis, 6).
        steps: Number, length and phase decay of the substeps.
    """
    a, b, centers, widths = hyper.alpha_z, hyper.beta_z, hyper.centers, hyper.widths
    s_end, k, decay, s = hyper.s_end, steps.k, steps.decay, state.s
    gx, gy, gz = state.execution.goal[0].tolist()
    gqx, gqy, gqz, gqw = state.execution.goal[1].tolist()
    yx, yy, yz = state.y.tolist()
    zx, zy, zz = state.z.tolist()
    qx, qy, qz, qw = state.q.tolist()
    ex, ey, ez = state.eta.tolist()
    no_force = [0.0] * 6
    for _ in range(steps.count):
        if s > s_end:
            psi = np.exp(-widths * (s - centers) ** 2)
            f = ((s / max(float(psi.sum()), 1e-300)) * psi @ weights).tolist()
        else:  # the demonstrated phase is over (progress 1): no forcing (see CartesianDMP)
            f = no_force
        # orientation error 2 log(q_g * conj(q)), shorter way
        cx = -gqw * qx + qw * gqx - (gqy * qz - gqz * qy)
        cy = -gqw * qy + qw * gqy - (gqz * qx - gqx * qz)
        cz = -gqw * qz + qw * gqz - (gqx * qy - gqy * qx)
        cw = gqw * qw + gqx * qx + gqy * qy + gqz * qz
        if cw < 0.0:
            cx, cy, cz, cw = -cx, -cy, -cz, -cw
        sin_half = math.sqrt(cx * cx + cy * cy + cz * cz)
        scale = 2.0 * math.atan2(sin_half, min(cw, 1.0)) / sin_half if sin_half > 1e-12 else 2.0
        zx += k * (a * (b * (gx - yx) - zx) + f[0])
        zy += k * (a * (b * (gy - yy) - zy) + f[1])
        zz += k * (a * (b * (gz - yz) - zz) + f[2])
        ex += k * (a * (b * scale * cx - ex) + f[3])
        ey += k * (a * (b * scale * cy - ey) + f[4])
        ez += k * (a * (b * scale * cz - ez) + f[5])
        yx += k * zx
        yy += k * zy
        yz += k * zz
        # q <- exp(h / (2 tau) eta) * q
        vx, vy, vz = 0.5 * k * ex, 0.5 * k * ey, 0.5 * k * ez
        half = math.sqrt(vx * vx + vy * vy + vz * vz)
        sc = math.sin(half) / half if half > 1e-12 else 1.0
        dx, dy, dz, dw = vx * sc, vy * sc, vz * sc, math.cos(half)
        qx, qy, qz, qw = (
            dw * qx + qw * dx + (dy * qz - dz * qy),
            dw * qy + qw * dy + (dz * qx - dx * qz),
            dw * qz + qw * dz + (dx * qy - dy * qx),
            dw * qw - (dx * qx + dy * qy + dz * qz),
        )
        n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
        s *= decay
    state.y = np.array([yx, yy, yz])
    state.z = np.array([zx, zy, zz])
    state.q = np.array([qx, qy, qz, qw])
    state.eta = np.array([ex, ey, ez])
    state.s = s
