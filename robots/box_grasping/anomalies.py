"""Anomaly injectors of the box-grasping world and their ground-truth definitions.

Each injector (:mod:`robots.anomaly`) is built by
:class:`robots.box_grasping.world.BoxGraspingWorld` from its configuration
(:mod:`robots.box_grasping.config`), samples its parameters once with the episode's generator,
and answers :meth:`BoxInjector.ground_truth` from simulator state only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pybullet as pb

from robots.anomaly import Injector
from robots.box_grasping.config import (
    BoxMissedConfig,
    PullTensioningConfig,
    PushFreeSpaceConfig,
    SlidesLockedConfig,
)
from robots.config import sample
from robots.disturbance import ExternalForce

if TYPE_CHECKING:  # for annotations only: the world imports this module
    from robots.box_grasping.world import BoxGraspingWorld


class BoxInjector(Injector):
    """Base of the box-grasping injectors: no effect, never anomalous (the nominal episode).

    The world reads two facts of its injector while it builds the scene: where the true box
    stands relative to the planning frame, and whether the slides' springs are replaced by a
    lock.
    """

    box_offset = np.zeros(2)  # m, in the box frame: where the true box stands vs box_target
    locks_slides = False


class BoxMissed(BoxInjector):
    """The box stands ``offset`` (box frame, m) away from ``box_target``, where the robot plans.

    Ground truth: anomalous from the first physics step at which the lowest slide foot corner,
    expressed in the ``box_target`` frame, is at or below the planned lip top (``z_B <=
    h/2 + 1 mm``), i.e. when the feet should have touched the rim of the side wall had the box
    been where planned, and anomalous from then on (the box stays missed).

    On a retry: the offset is a perception error; looking again finds the box where it stands
    (``box_target`` moves onto it) and the retried grasp aims at it. The ground truth keeps the
    first plan's frame: it is defined by where the box was believed to be.
    """

    def __init__(self, config: BoxMissedConfig, rng: np.random.Generator):
        self.config = config
        self.box_offset = np.array((sample(config.offset_x, rng), sample(config.offset_y, rng)))
        self.onset: float | None = None

    def after_physics_step(self, world: BoxGraspingWorld, t: float) -> None:
        if self.onset is None and world.lowest_foot_z(target=True) <= world.lip_top + 1e-3:
            self.onset = t

    def ground_truth(self, world: BoxGraspingWorld) -> bool:
        return self.onset is not None


class SlidesLocked(BoxInjector):
    """A hardware defect holds both slides at ``position`` (m) with up to ``max_force`` (N).

    The lock is on from the episode start (a position motor replaces the springs), but it cannot
    be noticed before the slides should first move. Ground truth: anomalous from the first
    physics step in which a slide touches the box (the first wall contact), and from then on.

    On a retry: a hardware defect, the slides stay locked; every try meets the same rigid wall
    (expect the recover policy to abort after its retries).
    """

    locks_slides = True

    def __init__(self, config: SlidesLockedConfig, rng: np.random.Generator):
        self.config = config
        self.position = sample(config.position, rng)
        self.max_force = sample(config.max_force, rng)

    def setup(self, world: BoxGraspingWorld) -> None:
        robot = world.robot
        c, body, slides = world.world.client, robot.panda.body_id, world.slide_joints
        for j in slides:
            pb.resetJointState(body, j, self.position, 0.0, physicsClientId=c)
        pb.setJointMotorControlArray(
            body,
            slides,
            pb.POSITION_CONTROL,
            targetPositions=[self.position] * len(slides),
            forces=[self.max_force] * len(slides),
            physicsClientId=c,
        )

    def ground_truth(self, world: BoxGraspingWorld) -> bool:
        return world.first_slide_contact is not None


class _Push(BoxInjector):
    """A person's push or pull on the TCP link, started at a chosen progress of a skill.

    Ground truth: anomalous while the force acts (``start <= t < start + duration``), and from
    then on if, while it acted, it did damage or lost the box: the sustained contact force
    passed the damage limit, the (not yet latched) box was shifted by more than 1 cm, or the
    slides, in contact with the box when the force began, lost that contact (the springs'
    tension is lost).

    On a retry: the push happens once; a retry passes its progress without one. A box it
    shifted is found where it now stands (the world's ``reperceive``).
    """

    def __init__(self, config: PushFreeSpaceConfig | PullTensioningConfig, rng):
        self.config = config
        self.progress = sample(config.progress, rng)
        self.force = sample(config.force, rng)
        self.duration = sample(config.duration, rng)
        self.direction = self._direction(rng)
        self.push: ExternalForce | None = None
        self.persistent = False
        self.contact_at_start: bool | None = None

    def _direction(self, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError

    def _force_base(self, world: BoxGraspingWorld) -> np.ndarray:
        return self.direction

    def on_tick(self, world: BoxGraspingWorld, skill: str, progress: float) -> None:
        if self.push is None and skill == self.config.skill and progress >= self.progress:
            force = self.force * self._force_base(world)
            self.push = ExternalForce(world.time, self.duration, tuple(force.tolist()))
            world.robot.disturbances.append(self.push)

    def after_physics_step(self, world: BoxGraspingWorld, t: float) -> None:
        if self.push is None or self.persistent or not self.push.active(t):
            return
        if self.contact_at_start is None:
            self.contact_at_start = world.slide_contact
        damaged = world.sustained_force > world.config.damage_force
        shifted = not world.latched and world.box_displacement() > 0.01
        lost = self.contact_at_start and not world.slide_contact and not world.latched
        self.persistent = damaged or shifted or lost

    def ground_truth(self, world: BoxGraspingWorld) -> bool:
        if self.push is None:
            return False
        return self.persistent or self.push.active(world.time)


class PushFreeSpace(_Push):
    __doc__ = (
        "A person pushes the gripper during the approach (direction from azimuth/elevation, "
        "base frame).\n\n" + (_Push.__doc__ or "")
    )

    def _direction(self, rng: np.random.Generator) -> np.ndarray:
        az = np.radians(sample(self.config.azimuth_deg, rng))
        el = np.radians(sample(self.config.elevation_deg, rng))
        return np.array((np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)))


class PullTensioning(_Push):
    __doc__ = (
        "A person pulls the gripper away from the box while the springs are tensioned "
        "(direction in the true box frame).\n\n" + (_Push.__doc__ or "")
    )

    def _direction(self, rng: np.random.Generator) -> np.ndarray:
        d = np.asarray(self.config.direction, float)
        return d / max(np.linalg.norm(d), 1e-12)

    def _force_base(self, world: BoxGraspingWorld) -> np.ndarray:
        return world.box_rotation() @ self.direction


INJECTORS = {
    BoxMissedConfig: BoxMissed,
    SlidesLockedConfig: SlidesLocked,
    PushFreeSpaceConfig: PushFreeSpace,
    PullTensioningConfig: PullTensioning,
}
