"""The presentation camera: a wide view of the task for the demo video, apart from the monitor.

The monitor's own camera is an 80x80 close-up made for the VLM; a person watching wants the
scene: the bottle, the stream and the glass (pouring), the gripper and the box (box grasping).
:class:`PresentationCamera` is a post-tick hook (``skills.executor.ExecutorSettings.hooks_post``)
that renders such a view with PyBullet's CPU renderer (``ER_TINY_RENDERER``) on the first
monitor tick at least ``1 / fps`` s after its last frame and keeps ``(tick index, rgb)``.

It leaves the episode alone: rendering reads the simulation and never steps it, and the
world's render hooks (the pouring world writes its visual-only liquid markers there) run before
each of its frames as before the monitor's (``PandaSim.before_frame``), so the markers are
where the monitor's next frame puts them anyway. The log of an episode is bit for bit the same
with and without it (``tests/test_demo_video.py`` over 1 s; checked over a whole overshoot
pair, both the closed run's and the forked twin's ``.npz`` logs byte for byte).

Cost (measured here on the shared 2-core machine, load about 3): a 640x480 frame of the pouring
scene, the arm drawn with the world's visual model (the decimated camera-grade meshes by
default, :mod:`robots.visual_model`), takes a median 165 ms (10-90 %: 130-190 ms; 150 frames of
12 s of closed-loop pouring), about 2 s of wall time per simulated second at 12.5 fps, against
0.7 s for the simulation and the monitor. The CPU renderer's cost is in the pixels at this size:
an empty 640x480 frame costs 28 ms, the textured floor plane (mostly behind the table) about
40 ms. A kept frame holds 0.9 MB. The monitor's camera and its 5 ms frames are unchanged.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from robots.camera import Camera
from robots.config import CameraConfig
from robots.task_world import TaskWorld
from skills.executor import Tick

FPS = 12.5  # frames per second of the demo video: the pouring monitor camera's rate

# The view per task world type (``world: type:`` in a task file), as camera poses in the base
# frame (m); ``rate_hz`` is replaced by the hook's fps.
VIEWS: dict[str, CameraConfig] = {
    # From the glass's +y side (the stream falls towards the camera) and above the rim: the
    # bottle, the stream and the glass in the middle, clear of the arm, from the start pose
    # to the pour. From +x (the monitor's side) the hand beside the glass hides the stream.
    "pouring": CameraConfig(
        eye=(0.52, 0.74, 0.4),
        target=(0.38, -0.04, 0.2),
        fov_deg=36.0,
        width=640,
        height=480,
        rate_hz=FPS,
    ),
    # From the box's +y side: the gripper coming down on the box's -x face (right), the box.
    "box_grasping": CameraConfig(
        eye=(0.62, 0.68, 0.36),
        target=(0.53, 0.0, 0.16),
        fov_deg=40.0,
        width=640,
        height=480,
        rate_hz=FPS,
    ),
}


def presentation_view(world_type: str, fps: float = FPS) -> CameraConfig:
    """The default view of ``world_type`` at ``fps`` frames per second.

    Raises:
        ValueError: No view is defined for this world type (naming the ones there are).
    """
    try:
        view = VIEWS[world_type]
    except KeyError:
        valid = ", ".join(sorted(VIEWS))
        raise ValueError(
            f"no presentation view for world type {world_type!r}; views: {valid} "
            "(add one to demo.run.presentation.VIEWS)"
        ) from None
    return replace(view, rate_hz=fps)


@dataclass
class VideoFrames:
    """An episode's frames for its video, each ``(tick index, rgb (H, W, 3) uint8)``: what the
    monitor's camera saw (kept frames) and the presentation camera's."""

    monitor: list[tuple[int, np.ndarray]] = field(default_factory=list)
    presentation: list[tuple[int, np.ndarray]] = field(default_factory=list)


class PresentationCamera:
    """A post-tick hook that renders a frame on the first tick ``1 / fps`` s or more after its
    last one and keeps ``(tick.index, rgb)`` in :attr:`frames`.

    In a process forked from the one that made it (the open-loop twin, :mod:`demo.run.twin`) it
    renders nothing: that run's frames are never seen.

    Args:
        render: Draws one frame (H, W, 3) uint8 (:meth:`for_world` makes one of a world).
        fps: Frames per (simulated) second.
    """

    def __init__(self, render: Callable[[], np.ndarray], fps: float = FPS):
        if not fps > 0.0:
            raise ValueError(f"presentation fps must be > 0, got {fps}")
        self.render = render
        self.period = 1.0 / fps
        self.frames: list[tuple[int, np.ndarray]] = []
        self._next_t = -np.inf
        self._pid = os.getpid()

    @classmethod
    def for_world(
        cls,
        world: TaskWorld,
        world_type: str,
        fps: float = FPS,
        view: CameraConfig | None = None,
    ) -> PresentationCamera:
        """The camera of ``world`` with ``view`` (default: :data:`VIEWS` of ``world_type``)."""
        view = presentation_view(world_type, fps) if view is None else view
        camera = Camera(world.world.client, view, scenery=world.world.scenery)
        robot = world.robot

        def render() -> np.ndarray:
            robot.before_frame()  # the world's visual-only markers, as for the monitor's frame
            return camera.render()

        return cls(render, fps)

    def __call__(self, tick: Tick) -> None:
        if tick.t + 1e-9 < self._next_t or os.getpid() != self._pid:
            return
        self.frames.append((tick.index, self.render()))
        self._next_t = tick.t + self.period
