"""An externally mounted RGB camera rendered with PyBullet's CPU renderer.

The scenery (the floor and the table: bodies that never move) is drawn once per camera pose and
light, alone in a scratch PyBullet client, and kept as a background with its depth buffer.
Each frame then draws the world with the scenery hidden and takes, per pixel, whichever of the
two is nearer: what one render of the whole scene shows, since the renderer keeps the nearest
fragment per pixel and lights every body on its own (no shadows). The floor and the table
cover most of the picture and the CPU renderer pays per covered pixel, so a frame costs less
(``moe-demo bench frame`` measures how much) and is bit for bit the same (the benchmark counts
the frames that differ over an episode; ``tests/test_robots_camera.py``).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import cv2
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
        scenery: The bodies kept as a background (see the module docstring), or None: every
            frame draws the whole scene.
    """

    def __init__(
        self,
        client: int,
        config: CameraConfig,
        eye_offset: np.ndarray | None = None,
        target_offset: np.ndarray | None = None,
        light_direction: tuple[float, float, float] = (0.4, -0.6, 1.0),
        scenery: Scenery | None = None,
    ):
        self.client = client
        self.config = config
        eye = np.asarray(config.eye, float) + (0.0 if eye_offset is None else eye_offset)
        target = np.asarray(config.target, float) + (
            0.0 if target_offset is None else target_offset
        )
        self.eye, self.target = eye, target  # m, base frame
        self.view = pb.computeViewMatrix(eye.tolist(), target.tolist(), config.up)
        self.projection = pb.computeProjectionMatrixFOV(
            config.fov_deg, config.width / config.height, config.near, config.far
        )
        self.light_direction = light_direction
        self.scenery = scenery
        # (what it was drawn for: view, projection, light, scenery colours), RGB, depth
        self._background: tuple[tuple, np.ndarray, np.ndarray] | None = None

    def render(self) -> np.ndarray:
        """One RGB frame (height, width, 3) uint8."""
        if self.scenery is None:
            return self._rgb_and_depth(self.client)[0]
        shapes = [_only_shape(self.client, body) for body in self.scenery.bodies]
        colours = tuple(colour for _, colour in shapes)
        key = (tuple(self.view), tuple(self.projection), tuple(self.light_direction), colours)
        if self._background is None or self._background[0] != key:
            self._background = (key, *self._draw_scenery(colours))
        _, background, background_depth = self._background
        with _hidden(self.client, shapes):
            rgb, depth = self._rgb_and_depth(self.client)
        behind = depth >= background_depth  # pixels where the scenery is nearer (or alone)
        # OpenCV's masked copy (the bool mask read as its 0/1 bytes) copies whole pixels:
        # numpy's copyto with the mask broadcast over the channels cost 16 times as much.
        return cv2.copyTo(background, behind.view(np.uint8), rgb)

    def moved(
        self,
        eye_shift: np.ndarray,
        target_shift: np.ndarray,
        light_shift: np.ndarray,
    ) -> Camera:
        """Another camera: the eye and the point looked at shifted (m, base frame) and the
        light direction shifted, the same image settings and scenery; this one unchanged."""
        return Camera(
            self.client,
            self.config,
            eye_offset=self.eye + eye_shift - np.asarray(self.config.eye, float),
            target_offset=self.target + target_shift - np.asarray(self.config.target, float),
            light_direction=tuple((np.asarray(self.light_direction) + light_shift).tolist()),
            scenery=self.scenery,
        )

    def whole_scene(self) -> Camera:
        """This camera (pose, light) drawing the whole scene in every frame, without a kept
        background: what :meth:`render` must equal (for tests and benchmarks)."""
        camera = copy.copy(self)
        camera.scenery, camera._background = None, None
        return camera

    def _draw_scenery(self, colours: tuple) -> tuple[np.ndarray, np.ndarray]:
        """RGB and depth of the scenery alone, built in a scratch client in its present
        colours."""
        scratch = pb.connect(pb.DIRECT)
        try:
            for body, colour in zip(self.scenery.build(scratch), colours, strict=True):
                pb.changeVisualShape(body, -1, rgbaColor=colour, physicsClientId=scratch)
            return self._rgb_and_depth(scratch)
        finally:
            pb.disconnect(scratch)

    def _rgb_and_depth(self, client: int) -> tuple[np.ndarray, np.ndarray]:
        """RGB (h, w, 3) uint8 and depth buffer (h, w) float32 of ``client``'s scene."""
        _, _, rgba, depth, _ = self._capture(pb.ER_NO_SEGMENTATION_MASK, client)
        h, w = self.config.height, self.config.width
        rgba = np.ascontiguousarray(rgba, dtype=np.uint8).reshape(h, w, 4)
        # The alpha channel dropped by OpenCV, a plain byte copy: numpy's copy of the strided
        # rgba[:, :, :3] cost 25 times as much (its inner loop moves 3 bytes at a time).
        rgb = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)
        return rgb, np.asarray(depth, dtype=np.float32).reshape(h, w)

    def body_mask(self) -> np.ndarray:
        """Which body each pixel of a frame from this pose shows: (height, width) int, the
        PyBullet body unique id, -1 for the background. Costs a second render: for training
        labels (what a frame can show), never in the control loop."""
        seg = self._capture(0, self.client)[4]
        return np.asarray(seg, dtype=np.int64).reshape(self.config.height, self.config.width)

    def _capture(self, flags: int, client: int) -> tuple:
        """``getCameraImage`` of ``client`` from this pose: (width, height, rgba, depth,
        segmentation)."""
        return pb.getCameraImage(
            self.config.width,
            self.config.height,
            self.view,
            self.projection,
            lightDirection=self.light_direction,
            shadow=0,
            renderer=pb.ER_TINY_RENDERER,
            flags=flags,
            physicsClientId=client,
        )


@dataclass(frozen=True)
class Scenery:
    """Bodies of the camera's world that never move, and how to add the same bodies to
    another client (``build(client)`` returns their ids there, in the order of ``bodies``).
    Each must have one visual shape, its colour as ``getVisualShapeData`` reports it."""

    bodies: tuple[int, ...]
    build: Callable[[int], tuple[int, ...]]


def _only_shape(client: int, body: int) -> tuple[int, tuple[float, ...]]:
    """A scenery body and the RGBA colour of its one visual shape."""
    data = pb.getVisualShapeData(body, physicsClientId=client)
    if len(data) != 1:
        raise ValueError(f"a scenery body has one visual shape; body {body} has {len(data)}")
    return body, tuple(data[0][7])


@contextmanager
def _hidden(client: int, shapes: list[tuple[int, tuple[float, ...]]]) -> Iterator[None]:
    """The (body, colour) shapes fully transparent (the renderer skips them) inside the block,
    then their own colours again."""
    for body, colour in shapes:
        pb.changeVisualShape(body, -1, rgbaColor=(*colour[:3], 0.0), physicsClientId=client)
    try:
        yield
    finally:
        for body, colour in shapes:
            pb.changeVisualShape(body, -1, rgbaColor=colour, physicsClientId=client)
