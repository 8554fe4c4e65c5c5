"""Argument checks shared by the DMP's parts: positions (m), poses and positive scalars.

Each check returns the value converted (float arrays, a normalised quaternion, a float) and
raises :class:`ValueError` naming the argument otherwise.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from skills.quaternion import check_quaternion, quat_normalize

Pose = tuple[np.ndarray, np.ndarray]  # position (3,) m, quaternion (4,) xyzw


def check_position(p: Any, name: str) -> np.ndarray:
    """A finite (3,) position in m."""
    p = np.asarray(p, dtype=float)
    if p.shape != (3,):
        raise ValueError(f"{name} must have shape (3,) in m, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} contains NaN or inf")
    return p


def check_pose(pose: Any, name: str) -> Pose:
    """A ``(position (3,), quaternion (4,))`` pair, the quaternion unit (then normalised)."""
    if not isinstance(pose, (tuple, list)) or len(pose) != 2:
        raise ValueError(f"{name} must be a (position (3,), quaternion (4,)) pair")
    p = check_position(pose[0], f"{name} position")
    q = np.asarray(pose[1], dtype=float)
    if q.shape != (4,):
        raise ValueError(f"{name} quaternion must have shape (4,) xyzw, got {q.shape}")
    q = check_quaternion(q, f"{name} quaternion")
    return p, quat_normalize(q)


def check_positive(x: Any, name: str, allow_zero: bool = False) -> float:
    """A finite number > 0 (>= 0 with ``allow_zero``), as a float."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {x!r}") from None
    if not np.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {x}")
    return x
