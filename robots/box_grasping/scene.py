"""PyBullet set-up of the box-grasping scene: the episode's draws, the box with its rim, the
planning frame ``box_target`` and the contact friction (frames: see
:mod:`robots.box_grasping.world`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as pb

from robots.box_grasping.config import BoxGraspingConfig
from robots.config import RandomisationConfig, sample

BOX_COLOUR = np.array((0.25, 0.45, 0.75))
LIP_COLOUR = np.array((0.15, 0.3, 0.55))


def rotation_matrix(quat: Any) -> np.ndarray:
    """The 3 x 3 rotation matrix of an xyzw quaternion."""
    return np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)


def joint_indices(client: int, body: int) -> dict[str, int]:
    """Joint name -> index of every joint of ``body`` (a link's index is its parent joint's)."""
    return {
        pb.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
        for j in range(pb.getNumJoints(body, physicsClientId=client))
    }


@dataclass(frozen=True)
class BoxDraws:
    """The scene's randomisation of one episode.

    Attributes:
        xy: m, the planned box centre's x, y (base frame).
        yaw: rad, the box's turn about the vertical.
        friction: The box's lateral friction coefficient.
        jitter: Per-channel colour offset of the box and its rim.
    """

    xy: np.ndarray
    yaw: float
    friction: float
    jitter: np.ndarray


def draw_randomisation(
    cfg: BoxGraspingConfig, r: RandomisationConfig, rng: np.random.Generator
) -> BoxDraws:
    """Draw the episode's scene, in a fixed order so that a seed fixes the episode; a draw that
    is switched off (a zero range) takes nothing from ``rng``."""
    xy = np.asarray(cfg.box_position, float) + np.asarray(r.object_offset)
    if r.object_position > 0.0:
        xy = xy + rng.uniform(-r.object_position, r.object_position, 2)
    yaw = float(np.radians(r.object_yaw_offset_deg))
    if r.object_yaw_deg > 0.0:
        yaw += float(np.radians(rng.uniform(-r.object_yaw_deg, r.object_yaw_deg)))
    friction = sample(r.friction, rng)
    jitter = np.zeros(3)
    if r.colour_jitter > 0.0:
        jitter = rng.uniform(-r.colour_jitter, r.colour_jitter, 3)
    return BoxDraws(xy, yaw, friction, jitter)


def create_box(
    client: int,
    cfg: BoxGraspingConfig,
    pose: tuple[np.ndarray, tuple[float, ...]],
    jitter: np.ndarray,
) -> int:
    """The box body with the rim (lip) on its ``-x_B`` side wall, at ``pose`` (position of
    its centre, quaternion), its colours offset by ``jitter``; returns its body id."""
    position, quat = pose
    hx, hy, hz = (s / 2.0 for s in cfg.box_size)
    box_rgb = np.clip(BOX_COLOUR + jitter, 0.0, 1.0)
    lip_rgb = np.clip(LIP_COLOUR + jitter, 0.0, 1.0)
    lip_half = (cfg.lip_depth / 2.0, cfg.lip_width / 2.0, cfg.lip_thickness / 2.0)
    lip_centre = (-hx - lip_half[0], 0.0, hz - lip_half[2])
    col = pb.createCollisionShapeArray(
        [pb.GEOM_BOX, pb.GEOM_BOX],
        halfExtents=[(hx, hy, hz), lip_half],
        collisionFramePositions=[(0.0, 0.0, 0.0), lip_centre],
        physicsClientId=client,
    )
    vis = pb.createVisualShapeArray(
        [pb.GEOM_BOX, pb.GEOM_BOX],
        halfExtents=[(hx, hy, hz), lip_half],
        visualFramePositions=[(0.0, 0.0, 0.0), lip_centre],
        rgbaColors=[(*box_rgb, 1.0), (*lip_rgb, 1.0)],
        physicsClientId=client,
    )
    return pb.createMultiBody(
        baseMass=cfg.box_mass,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=position.tolist(),
        baseOrientation=quat,
        physicsClientId=client,
    )


def create_frame(client: int, position: np.ndarray, quat: tuple[float, ...]) -> int:
    """A body without collision or visual shape that marks a pose (the planning frame)."""
    return pb.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=-1,
        baseVisualShapeIndex=-1,
        basePosition=position.tolist(),
        baseOrientation=quat,
        physicsClientId=client,
    )


def set_friction(
    client: int, box: tuple[int, float], gripper: tuple[int, tuple[int, ...], float]
) -> None:
    """Lateral friction of the ``box`` (body, coefficient) and of the ``gripper``'s contact
    links (robot body, link indices, coefficient)."""
    box_id, box_friction = box
    body, links, gripper_friction = gripper
    pb.changeDynamics(box_id, -1, lateralFriction=box_friction, physicsClientId=client)
    for link in links:
        pb.changeDynamics(body, link, lateralFriction=gripper_friction, physicsClientId=client)
