"""The action and observation spaces of a task environment (:mod:`demo.envs.task_env`), and the
action's checks.

Every pose is in the world frame, which is the robot's base frame here: positions in m,
quaternions (x, y, z, w), twists ``[v (m/s), omega (rad/s)]``, forces N, torques Nm, joint
angles rad. Real-valued boxes are float64: the setpoints reach the impedance controller as
float64, and a float32 action would round them (a 0.6 m coordinate by up to 30 nm), so the
project's DMP policy could not reproduce its own runs bit for bit.

Action (``Dict``):

``position`` (3,), ``quaternion`` (4,)
    The setpoint's pose. A quaternion further than 1e-3 from unit norm is normalised first;
    one of norm zero is refused.
``twist`` (6,)
    The setpoint's twist, fed forward to the controller; within an environment step the pose
    moves on with it to first order (``skills.execution.stepper.extrapolate``). Zero: the pose
    is held for the whole step.
``progress`` (1,)
    The running skill's phase in [0, 1] as the policy knows it; the monitor judges the
    features against the skill's course at this phase.
``next_skill``
    1: the running skill has ended and this setpoint begins the next one (after the last
    skill: the settle phase, at the end of which the episode ends as a success); 0: it goes on.

Neither shipped task has a gripper to command (the pouring bottle is held from the start, the
box-grasping gripper is a passive spring mechanism), so no action component stands for one.

Observation (``Dict``): ``time`` (s since the episode began), ``joint_positions`` and
``joint_velocities`` of the arm's 7 joints, ``ee_position``, ``ee_quaternion``, ``ee_twist``
(the TCP, measured), ``setpoint`` (13: the last commanded position, quaternion and twist),
``objects`` (each named scene object's pose as the robot perceives it: position then
quaternion, 7), and from the last monitor tick: ``wrench`` (6, the wrist sensor's, low-passed),
``features`` (every feature group of the running skill, :mod:`skills.features`) and ``tick``
(1 if a tick fell into this step). With a camera: ``frame`` (the monitor camera's last frame,
H x W x 3 uint8) and ``frame_fresh`` (1 if it was taken in this step).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from skills.features import FEATURE_SIZES

QUATERNION_TOLERANCE = 1e-3  # |norm - 1| the controller takes as it is (it normalises)
ARM_JOINTS = 7  # the Panda's arm; the fingers or slides of a tool are not observed
# Bounds of the setpoint: beyond 2 m of the base, 2 m/s or 2 pi rad/s no Panda goes.
REACH = 2.0  # m
MAX_LINEAR_SPEED = 2.0  # m/s
MAX_ANGULAR_SPEED = 2.0 * np.pi  # rad/s
SETPOINT_SIZE = 13  # position 3, quaternion 4, twist 6
POSE_SIZE = 7  # position 3, quaternion 4


def _box(low: float | np.ndarray, high: float | np.ndarray, shape: tuple[int, ...]) -> spaces.Box:
    return spaces.Box(low=low, high=high, shape=shape, dtype=np.float64)


def _unbounded(n: int) -> spaces.Box:
    return _box(-np.inf, np.inf, (n,))


def action_space() -> spaces.Dict:
    """The setpoint a policy sends each step (module docstring)."""
    twist_high = np.array([MAX_LINEAR_SPEED] * 3 + [MAX_ANGULAR_SPEED] * 3)
    return spaces.Dict(
        {
            "position": _box(-REACH, REACH, (3,)),
            "quaternion": _box(-1.0, 1.0, (4,)),
            "twist": _box(-twist_high, twist_high, (6,)),
            "progress": _box(0.0, 1.0, (1,)),
            "next_skill": spaces.Discrete(2),
        }
    )


def observation_space(
    objects: Sequence[str], frame_shape: tuple[int, int, int] | None
) -> spaces.Dict:
    """The observation of a task whose scene names ``objects``; ``frame_shape`` (H, W, 3) of
    the monitor camera, None without one (module docstring)."""
    entries: dict[str, spaces.Space] = {
        "time": _box(0.0, np.inf, (1,)),
        "joint_positions": _unbounded(ARM_JOINTS),
        "joint_velocities": _unbounded(ARM_JOINTS),
        "ee_position": _unbounded(3),
        "ee_quaternion": _unbounded(4),
        "ee_twist": _unbounded(6),
        "setpoint": _unbounded(SETPOINT_SIZE),
        "objects": spaces.Dict({name: _unbounded(POSE_SIZE) for name in objects}),
        "wrench": _unbounded(6),
        "features": spaces.Dict({g: _unbounded(n) for g, n in FEATURE_SIZES.items()}),
        "tick": spaces.Discrete(2),
    }
    if frame_shape is not None:
        entries["frame"] = spaces.Box(0, 255, frame_shape, dtype=np.uint8)
        entries["frame_fresh"] = spaces.Discrete(2)
    return spaces.Dict(entries)


def make_action(
    position: np.ndarray,
    quaternion: np.ndarray,
    twist: np.ndarray | None = None,
    progress: float = 0.0,
    next_skill: bool = False,
) -> dict[str, Any]:
    """An environment action (:mod:`demo.envs.spaces`): a setpoint pose (m, xyzw, world
    frame) with its twist (6,: m/s, rad/s; None: held), the skill's phase, and whether it
    begins the next skill."""
    return {
        "position": np.array(position, dtype=float),
        "quaternion": np.array(quaternion, dtype=float),
        "twist": np.zeros(6) if twist is None else np.array(twist, dtype=float),
        "progress": np.array([progress], dtype=float),
        "next_skill": int(next_skill),
    }


def parse_action(
    action: Mapping[str, Any],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, bool]:
    """``(position, quaternion, twist, progress, next_skill)`` of an action (see
    :mod:`demo.envs.spaces`), checked.

    Raises:
        ValueError: A key is missing, or a value has the wrong shape, is not finite, or lies
            outside its range (the message names the key).
    """
    if not isinstance(action, Mapping):
        raise ValueError(f"action: expected a dict (demo.envs.spaces), got {type(action).__name__}")
    missing = sorted({"position", "quaternion", "twist", "progress", "next_skill"} - set(action))
    if missing:
        raise ValueError(f"action: missing {missing}")
    p = _vector(action, "position", 3, "m, world frame")
    q = _vector(action, "quaternion", 4, "x, y, z, w")
    twist = _vector(action, "twist", 6, "v m/s then omega rad/s, world frame")
    norm = math.sqrt(float(q @ q))
    if norm == 0.0:
        raise ValueError("action['quaternion']: norm 0, not an orientation")
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        q = q / norm
    progress = _vector(action, "progress", 1, "in [0, 1]")[0]
    if not -1e-6 <= progress <= 1.0 + 1e-6:
        raise ValueError(f"action['progress']: {progress} is outside [0, 1]")
    next_skill = action["next_skill"]
    if next_skill not in (0, 1):
        raise ValueError(f"action['next_skill']: expected 0 or 1, got {next_skill!r}")
    return p, q, twist, float(progress), bool(next_skill)


def _vector(action: Mapping[str, Any], key: str, n: int, what: str) -> np.ndarray:
    try:
        value = np.array(action[key], dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"action[{key!r}]: expected {n} numbers ({what})") from None
    if value.shape != (n,) or not np.isfinite(value).all():
        raise ValueError(f"action[{key!r}]: expected {n} finite numbers ({what}), got {value}")
    return value
