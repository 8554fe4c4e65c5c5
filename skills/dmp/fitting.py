r"""Learning a DMP's parameters from demonstrations.

Weights solve ridge regression over all demonstration samples, stacked::

    w = argmin sum_k |Phi_k w - f_target,k|^2 / N + regularization |w|^2
    f_target,p = tau^2 ddy - alpha_z (beta_z (g - y) - tau dy)
    f_target,o = tau^2 domega - alpha_z (beta_z 2 log(q_g * conj(q)) - tau omega)

each demonstration with its own ``tau`` (its duration) and goal (its last sample); ``Phi_k`` is
the basis (:meth:`DMPHyperparameters.basis`) at the sample's phase ``s = exp(-alpha_s t / tau)``.
Velocities and accelerations are finite differences (``np.gradient``); the angular velocity
is ``omega = 2 (dq/dt * conj(q))`` (its vector part, rad/s, frame ``F``).

The start and goal are the means over the demonstrations (positions averaged, quaternions by
the sign-aligned normalised mean), ``tau`` the mean duration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from skills.dmp.parameters import DMPHyperparameters, DMPParameters
from skills.dmp.validation import Pose, check_pose
from skills.quaternion import (
    check_quaternion,
    pose_in_frame,
    quat_conjugate,
    quat_error,
    quat_multiply,
    quat_normalize,
)

__all__ = ["Demonstration", "fit_parameters"]


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstrated motion: ``times`` (T,) s, ``positions`` (T, 3) m, ``quaternions`` (T, 4).

    Times must be strictly increasing (any origin). Quaternions must be unit; they are made
    sign-continuous (``q`` and ``-q`` are the same rotation) so finite differences are valid.
    """

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        p = np.asarray(self.positions, dtype=float)
        q = np.asarray(self.quaternions, dtype=float)
        if t.ndim != 1 or t.shape[0] < 5:
            raise ValueError(f"demonstration times must have shape (T,) with T >= 5, got {t.shape}")
        n = t.shape[0]
        if p.shape != (n, 3):
            raise ValueError(f"demonstration positions must have shape ({n}, 3), got {p.shape}")
        if q.shape != (n, 4):
            raise ValueError(f"demonstration quaternions must have shape ({n}, 4), got {q.shape}")
        for arr, name in ((t, "times"), (p, "positions")):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"demonstration {name} contain NaN or inf")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("demonstration times must be strictly increasing")
        q = quat_normalize(check_quaternion(q, "demonstration quaternions"))
        # Sign continuity: flip any sample pointing away from its predecessor.
        flips = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0.0, -1.0, 1.0))
        q[1:] *= flips[:, None]
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "quaternions", q)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return float(self.times[-1] - self.times[0])

    def in_frame(self, object_pose: Pose) -> Demonstration:
        """The same motion expressed in an object frame given by its base-frame pose."""
        p_o, q_o = check_pose(object_pose, "object_pose")
        p_rel, q_rel = pose_in_frame(self.positions, self.quaternions, p_o, q_o)
        return Demonstration(self.times, p_rel, q_rel)


def fit_parameters(
    hyper: DMPHyperparameters,
    demonstrations: Demonstration | Sequence[Demonstration],
    object_poses: Sequence[Pose] | None = None,
) -> DMPParameters:
    """Weights, mean start, goal and duration from one or more demonstrations.

    Args:
        hyper: The DMP's hyperparameters (basis, gains, regularisation).
        demonstrations: Demonstrations in the base frame when ``object_poses`` is given,
            otherwise already in the DMP frame ``F`` (see :meth:`Demonstration.in_frame`).
        object_poses: Base-frame object pose at each demonstration, one per demonstration.

    Returns:
        The fitted parameters, frame ``F``.
    """
    if isinstance(demonstrations, Demonstration):
        demonstrations = [demonstrations]
    demos = list(demonstrations)
    if not demos or not all(isinstance(d, Demonstration) for d in demos):
        raise ValueError("demonstrations must be a non-empty sequence of Demonstration")
    if object_poses is not None:
        if len(object_poses) != len(demos):
            raise ValueError(
                f"object_poses has {len(object_poses)} entries for {len(demos)} demonstrations"
            )
        demos = [d.in_frame(pose) for d, pose in zip(demos, object_poses, strict=True)]
    return DMPParameters(
        weights=_regress_weights(hyper, demos),
        start_position=np.mean([d.positions[0] for d in demos], axis=0),
        start_quaternion=_mean_quaternion(np.array([d.quaternions[0] for d in demos])),
        goal_position=np.mean([d.positions[-1] for d in demos], axis=0),
        goal_quaternion=_mean_quaternion(np.array([d.quaternions[-1] for d in demos])),
        tau=float(np.mean([d.duration for d in demos])),
        n_demonstrations=len(demos),
    )


def _regress_weights(hyper: DMPHyperparameters, demos: list[Demonstration]) -> np.ndarray:
    """The ridge-regression weights (n_basis, 6) over every sample of ``demos`` (frame F)."""
    a, b = hyper.alpha_z, hyper.beta_z
    features, targets = [], []
    for d in demos:
        t = d.times - d.times[0]
        tau = t[-1]
        y, q = d.positions, d.quaternions
        dy = np.gradient(y, t, axis=0)
        ddy = np.gradient(dy, t, axis=0)
        dq = np.gradient(q, t, axis=0)
        omega = 2.0 * quat_multiply(dq, quat_conjugate(q))[:, :3]
        domega = np.gradient(omega, t, axis=0)
        f_p = tau**2 * ddy - a * (b * (y[-1] - y) - tau * dy)
        e_o = quat_error(q[-1], q)
        f_o = tau**2 * domega - a * (b * e_o - tau * omega)
        features.append(hyper.basis(np.exp(-hyper.alpha_s * t / tau)))
        targets.append(np.hstack([f_p, f_o]))
    phi = np.vstack(features)
    target = np.vstack(targets)
    n = phi.shape[0]
    gram = phi.T @ phi / n + hyper.regularization * np.eye(hyper.n_basis)
    return np.linalg.solve(gram, phi.T @ target / n)


def _mean_quaternion(qs: np.ndarray) -> np.ndarray:
    """Sign-aligned normalised mean of nearby unit quaternions (N, 4)."""
    qs = qs * np.where(qs @ qs[0] < 0.0, -1.0, 1.0)[:, None]
    return quat_normalize(np.mean(qs, axis=0))
