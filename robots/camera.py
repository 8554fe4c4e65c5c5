"""An externally mounted RGB camera rendered with PyBullet's CPU renderer."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from robots.config import CameraConfig


class Camera:
    """Renders H x W x 3 uint8 RGB frames from a fixed pose (``ER_TINY_RENDERER``).

    The CPU renderer's cost is in the triangles more than the pixels: an 80x80 frame of the
    pouring scene costs about 5 ms with the decimated arm (:mod:`robots.visual_model`), 36 ms
    with pybullet_data's detailed meshes. Callers render only when the camera is due.

    Args:
        client: PyBullet client id.
        config: Pose, field of view, resolution and rate.
        eye_offset: Per-episode jitter of the eye position (m), from the randomiser.
        target_offset: Per-episode jitter of the point looked at (m): turns the camera.
        light_direction: Direction of the light (base frame), for lighting randomisation.
    """

    def __init__(
        self,
        client: int,
        config: CameraConfig,
        eye_offset: np.ndarray | None = None,
        target_offset: np.ndarray | None = None,
        light_direction: tuple[float, float, float] = (0.4, -0.6, 1.0),
    ):
        self.client = client
        self.config = config
        eye = np.asarray(config.eye, float) + (0.0 if eye_offset is None else eye_offset)
        target = np.asarray(config.target, float) + (
            0.0 if target_offset is None else target_offset
        )
        self.view = pb.computeViewMatrix(eye.tolist(), target.tolist(), config.up)
        self.projection = pb.computeProjectionMatrixFOV(
            config.fov_deg, config.width / config.height, config.near, config.far
        )
        self.light_direction = light_direction

    def render(self) -> np.ndarray:
        """One RGB frame (height, width, 3) uint8."""
        rgba = self._capture(pb.ER_NO_SEGMENTATION_MASK)[2]
        h, w = self.config.height, self.config.width
        return np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()

    def body_mask(self) -> np.ndarray:
        """Which body each pixel of a frame from this pose shows: (height, width) int, the
        PyBullet body unique id, -1 for the background. Costs a second render: for training
        labels (what a frame can show), never in the control loop."""
        seg = self._capture(0)[4]
        return np.asarray(seg, dtype=np.int64).reshape(self.config.height, self.config.width)

    def _capture(self, flags: int) -> tuple:
        """``getCameraImage`` from this pose: (width, height, rgba, depth, segmentation)."""
        return pb.getCameraImage(
            self.config.width,
            self.config.height,
            self.view,
            self.projection,
            lightDirection=self.light_direction,
            shadow=0,
            renderer=pb.ER_TINY_RENDERER,
            flags=flags,
            physicsClientId=self.client,
        )
