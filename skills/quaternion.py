"""Unit-quaternion and rigid-pose math, quaternions in ``(x, y, z, w)`` order.

Conventions used throughout ``skills``:
    * A quaternion ``q = (x, y, z, w) = (sin(theta/2) n, cos(theta/2))`` is the rotation by the
      angle ``theta`` (rad) about the unit axis ``n``; the same order as PyBullet and
      :mod:`skills.robot`.
    * Products are Hamilton products; ``quat_multiply(a, b)`` applies ``b`` first, then ``a``
      (like rotation matrices ``R_a @ R_b``).
    * Logarithmic map (Ude et al. 2014): ``log(q) = (theta / 2) n``, a 3-vector whose norm is
      *half* the rotation angle; :func:`quat_exp` is its inverse,
      ``exp(v) = (sin|v| v/|v|, cos|v|)``. The rotation vector is ``2 log(q) = theta n``.
    * Double cover: ``q`` and ``-q`` are the same rotation; :func:`quat_log`,
      :func:`quat_to_rotvec` and :func:`quat_error` pick the representative with ``w >= 0``,
      i.e. the shorter way round (``theta`` in ``[0, pi]``).
    * Orientation error (Ude et al. 2014): ``e_o = 2 log(q_goal * conj(q))`` (rad), the rotation
      vector, expressed in the frame ``q`` and ``q_goal`` are expressed in, that turns ``q``
      into ``q_goal``.
    * A pose is a pair ``(p, q)``: position (3,) in m and orientation (4,). ``T_a_in_b`` maps
      coordinates in frame ``a`` to frame ``b``: ``x_b = R(q) x_a + p``.

All functions accept leading batch axes (``(..., 4)``, ``(..., 3)``) and are pure numpy.
Single quaternions and vectors (no batch axis) of :func:`quat_multiply`, :func:`quat_conjugate`,
:func:`quat_log` and :func:`quat_exp` take a Python-float path: these run every control step,
where numpy's per-call overhead on 3- and 4-vectors costs ten times the arithmetic. Both paths
do the same IEEE operations in the same order (numpy sums 3 elements left to right,
``(a + b) + c``; the arctangent stays numpy's, which can differ from ``math.atan2`` in the last
bit), so they agree bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "QUAT_IDENTITY",
    "check_quaternion",
    "pose_compose",
    "pose_in_frame",
    "pose_inverse",
    "quat_conjugate",
    "quat_error",
    "quat_exp",
    "quat_from_matrix",
    "quat_from_rotvec",
    "quat_log",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_to_matrix",
    "quat_to_rotvec",
]

QUAT_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])

# Below this half-angle the series expansions of sin(x)/x are used to stay exact at zero.
_SMALL = 1e-8


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross is several times slower on small arrays; this runs in every DMP substep.
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def check_quaternion(q: np.ndarray, name: str = "quaternion", atol: float = 1e-6) -> np.ndarray:
    """Validate unit quaternion(s) of shape ``(..., 4)``; return them as float arrays.

    Raises:
        ValueError: On a wrong shape, non-finite values, or a norm further than ``atol`` from 1.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise ValueError(f"{name} must have shape (..., 4) in (x, y, z, w) order, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name} contains NaN or inf")
    norm = np.linalg.norm(q, axis=-1)
    if np.any(np.abs(norm - 1.0) > atol):
        worst = float(norm.flat[np.argmax(np.abs(norm - 1.0))])
        raise ValueError(f"{name} must be a unit quaternion (norm 1 +- {atol}), got norm {worst}")
    return q


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Scale quaternion(s) to unit norm.

    Raises:
        ValueError: If a quaternion has (near) zero norm or is not finite.
    """
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
        raise ValueError("cannot normalise a zero or non-finite quaternion")
    return q / norm


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate ``(-x, -y, -z, w)``; the inverse rotation for unit quaternions."""
    q = np.asarray(q, dtype=float)
    if q.shape == (4,):
        x, y, z, w = q.tolist()
        return np.array((-x, -y, -z, w))
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def _multiply4(
    a: tuple[float, float, float, float] | list[float],
    b: tuple[float, float, float, float] | list[float],
) -> tuple[float, float, float, float]:
    """Hamilton product of two single quaternions on floats, as :func:`quat_multiply` does it:
    ``v = (a_w b_v + b_w a_v) + a_v x b_v``, ``w = a_w b_w - a_v . b_v``."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        (aw * bx + bw * ax) + (ay * bz - az * by),
        (aw * by + bw * ay) + (az * bx - ax * bz),
        (aw * bz + bw * az) + (ax * by - ay * bx),
        aw * bw - ((ax * bx + ay * by) + az * bz),
    )


def _exp3(vx: float, vy: float, vz: float) -> tuple[float, float, float, float]:
    """:func:`quat_exp` of a single 3-vector on floats."""
    half = math.sqrt((vx * vx + vy * vy) + vz * vz)
    scale = math.sin(half) / half if half > _SMALL else 1.0 - half * half / 6.0
    return (vx * scale, vy * scale, vz * scale, math.cos(half))


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (rotate by ``b``, then by ``a``), broadcasting."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape == (4,) and b.shape == (4,):
        return np.array(_multiply4(a.tolist(), b.tolist()))
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    v = aw * bv + bw * av + _cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def quat_log(q: np.ndarray) -> np.ndarray:
    """Logarithmic map of unit quaternion(s): ``(theta / 2) n``, shape ``(..., 3)``.

    The representative with ``w >= 0`` is used, so ``|log(q)| <= pi / 2``.
    """
    q = np.asarray(q, dtype=float)
    if q.shape == (4,):
        x, y, z, w = q.tolist()
        if w < 0.0:
            x, y, z, w = -x, -y, -z, -w
        w = min(max(w, -1.0), 1.0)
        sin_half = math.sqrt((x * x + y * y) + z * z)
        half = float(np.arctan2(sin_half, w))
        scale = half / sin_half if sin_half > _SMALL else 1.0 + half * half / 6.0
        return np.array((x * scale, y * scale, z * scale))
    sign = np.where(q[..., 3:] < 0.0, -1.0, 1.0)
    v = q[..., :3] * sign
    w = np.clip(q[..., 3:] * sign, -1.0, 1.0)
    sin_half = np.linalg.norm(v, axis=-1, keepdims=True)
    half = np.arctan2(sin_half, w)
    # half / sin(half) -> 1 as half -> 0
    scale = np.where(sin_half > _SMALL, half / np.maximum(sin_half, _SMALL), 1.0 + half**2 / 6.0)
    return v * scale


def quat_exp(v: np.ndarray) -> np.ndarray:
    """Exponential map ``exp(v) = (sin|v| v/|v|, cos|v|)``: rotation by ``2 |v|`` about ``v``."""
    v = np.asarray(v, dtype=float)
    if v.shape == (3,):
        return np.array(_exp3(*v.tolist()))
    half = np.linalg.norm(v, axis=-1, keepdims=True)
    scale = np.where(half > _SMALL, np.sin(half) / np.maximum(half, _SMALL), 1.0 - half**2 / 6.0)
    return np.concatenate([v * scale, np.cos(half)], axis=-1)


def quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Quaternion of the rotation vector ``r = theta n`` (rad): ``exp(r / 2)``."""
    return quat_exp(0.5 * np.asarray(r, dtype=float))


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector ``theta n = 2 log(q)`` (rad), ``theta`` in ``[0, pi]`` (shorter way)."""
    return 2.0 * quat_log(q)


def quat_error(q_goal: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Orientation error ``2 log(q_goal * conj(q))`` (rad), Ude et al. 2014.

    The rotation vector (in the common frame of ``q`` and ``q_goal``) that turns ``q`` into
    ``q_goal`` the shorter way round.
    """
    return quat_to_rotvec(quat_multiply(q_goal, quat_conjugate(q)))


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vector(s) ``v`` (..., 3) by unit quaternion(s) ``q``: ``R(q) v``."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    u, w = q[..., :3], q[..., 3:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of unit quaternion(s)."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    m[..., 0, 1] = 2.0 * (x * y - z * w)
    m[..., 0, 2] = 2.0 * (x * z + y * w)
    m[..., 1, 0] = 2.0 * (x * y + z * w)
    m[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    m[..., 1, 2] = 2.0 * (y * z - x * w)
    m[..., 2, 0] = 2.0 * (x * z - y * w)
    m[..., 2, 1] = 2.0 * (y * z + x * w)
    m[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return m


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (..., 4), ``w >= 0``, of rotation matrix(es) (..., 3, 3).

    Uses the numerically stable branch (largest diagonal term) per matrix.
    """
    m = np.asarray(m, dtype=float)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrix must have shape (..., 3, 3), got {m.shape}")
    batch = m.shape[:-2]
    flat = m.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, r in enumerate(flat):
        trace = r[0, 0] + r[1, 1] + r[2, 2]
        if trace > 0.0:
            s = 2.0 * np.sqrt(1.0 + trace)
            out[i, :3] = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
            out[i, 3] = 0.25 * s
        else:
            k = int(np.argmax(np.diag(r)))
            j, l = (k + 1) % 3, (k + 2) % 3
            s = 2.0 * np.sqrt(max(1.0 + r[k, k] - r[j, j] - r[l, l], 0.0))
            out[i, k] = 0.25 * s
            out[i, j] = (r[j, k] + r[k, j]) / s
            out[i, l] = (r[l, k] + r[k, l]) / s
            out[i, 3] = (r[l, j] - r[j, l]) / s
    out = quat_normalize(out)
    out *= np.where(out[:, 3:] < 0.0, -1.0, 1.0)
    return out.reshape(batch + (4,))


def pose_inverse(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of the pose ``T = (p, q)``: ``(-R^T p, conj(q))``."""
    q_inv = quat_conjugate(q)
    return -quat_rotate(q_inv, p), q_inv


def pose_compose(
    p_ab: np.ndarray, q_ab: np.ndarray, p_bc: np.ndarray, q_bc: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Compose poses ``T_ac = T_ab T_bc`` (b in a, c in b give c in a)."""
    return np.asarray(p_ab, dtype=float) + quat_rotate(q_ab, p_bc), quat_multiply(q_ab, q_bc)


def pose_in_frame(
    p_a: np.ndarray, q_a: np.ndarray, p_b: np.ndarray, q_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of ``A`` in frame ``B``, both given in a common frame: ``T_b^-1 T_a``.

    Example: ``pose_in_frame(p_tcp_base, q_tcp_base, p_glass_base, q_glass_base)`` is the TCP pose
    relative to the glass (``pose_rel_glass``).
    """
    q_b_inv = quat_conjugate(q_b)
    p_rel = quat_rotate(q_b_inv, np.asarray(p_a, dtype=float) - np.asarray(p_b, dtype=float))
    return p_rel, quat_multiply(q_b_inv, q_a)
