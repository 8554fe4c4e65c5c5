"""Anomaly injectors of the pouring world and their ground-truth definitions.

Each injector (:mod:`robots.anomaly`) is built by :class:`robots.pouring.world.PouringWorld` from
its configuration (:mod:`robots.pouring.config`), samples its parameters once with the episode's
generator, and answers :meth:`PouringInjector.ground_truth` from simulator state only. Whatever
the injector, a spill makes the rest of the episode anomalous
(:meth:`robots.pouring.world.PouringWorld.ground_truth`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pybullet as pb

from robots.anomaly import Injector
from robots.config import sample
from robots.disturbance import ExternalForce
from robots.pouring.config import (
    DrippingConfig,
    EmptyBottleConfig,
    GlassMovedConfig,
    OvershootConfig,
    PerturbationConfig,
)

if TYPE_CHECKING:  # for annotations only: the world imports this module
    from robots.pouring.world import PouringWorld


class PouringInjector(Injector):
    """Base of the pouring injectors: no effect, never anomalous (the nominal episode).

    The world reads facts of its injector while it builds the scene (where the pour target
    stands, how much juice the bottle holds) and on every liquid step (how much of the outflow
    clings to the bottle, where a person has slid the glass).
    """

    target_offset = np.zeros(3)  # m, base frame: the pour target's offset from the glass
    film_fraction = 0.0  # share of the bottle's outflow that runs down its outside, now
    film_drain_time = np.inf  # s, time constant of that film dripping off

    def initial_fill_ml(self, sampled_ml: float) -> float:
        """The juice (ml) in the bottle at the start, given the episode's sampled fill."""
        return sampled_ml

    def move_glass(self, world: PouringWorld, t: float) -> None:
        """Every liquid step before the liquid moves, with the sim time (s): a person may slide
        the glass here (``world.glass_base``)."""


class Overshoot(PouringInjector):
    """The pour target lies ``distance`` beyond the glass along ``direction_deg``.

    Ground truth: anomalous from the first spilled particle on (then for the rest of the
    episode). The offset pose is visible before liquid flows, so a detector may flag it early
    (negative delay).

    On a retry: the offset is a perception error (the glass was mislocated), so looking again
    finds the glass where it stands; the retried pour aims at it.
    """

    def __init__(self, config: OvershootConfig, rng: np.random.Generator):
        self.config = config
        d, yaw = sample(config.distance, rng), np.radians(sample(config.direction_deg, rng))
        self.target_offset = np.array((d * np.cos(yaw), d * np.sin(yaw), 0.0))

    def on_reperceive(self, world: PouringWorld, name: str) -> None:
        if name == "pour_target":
            self.target_offset = np.zeros(3)


class Dripping(PouringInjector):
    """From ``start_progress`` of the skill on, ``fraction`` of the outflow runs down the
    outside of the bottle and drips off it (time constant ``drain_time``).

    Ground truth: anomalous from the first spilled particle on.

    On a retry: the bottle's outside stays wet and the film goes on dripping (nothing a look
    at the glass changes).
    """

    def __init__(self, config: DrippingConfig, rng: np.random.Generator):
        self.config = config
        self.start_progress = sample(config.start_progress, rng)
        self.fraction = sample(config.fraction, rng)
        self.film_drain_time = sample(config.drain_time, rng)

    def on_tick(self, world: PouringWorld, skill: str, progress: float) -> None:
        if skill == self.config.skill and progress >= self.start_progress:
            self.film_fraction = self.fraction  # dripping from now on


class PlannedPush(NamedTuple):
    """One push of the ``perturbation`` anomaly, drawn at set-up."""

    progress: float  # of the skill, when it starts
    force: float  # N
    duration: float  # s
    yaw: float  # rad, base frame
    rise_time: float  # s
    elevation: float = 0.0  # rad above the horizontal


class Perturbation(PouringInjector):
    """A person pushes the arm: ``pushes`` forces on the TCP during the skill.

    Ground truth: anomalous while a push's force acts (``ExternalForce.active``); after a push
    has begun, any spilled particle makes the rest of the episode anomalous.

    On a retry: each push happens once, at its progress of the first try; a retry passes that
    progress again without a push (the person's push has ended).
    """

    def __init__(self, config: PerturbationConfig, rng: np.random.Generator):
        self.config = config
        self.pushes: list[PlannedPush] = []
        p = sample(config.progress, rng)
        for _ in range(config.pushes):
            self.pushes.append(
                PlannedPush(
                    p,
                    sample(config.force, rng),
                    sample(config.duration, rng),
                    np.radians(sample(config.direction_deg, rng)),
                    sample(config.rise_time, rng),
                    # drawn last: a fixed elevation (the default) draws nothing, so a
                    # scenario without an elevation range keeps its other draws
                    np.radians(sample(config.elevation_deg, rng)),
                )
            )
            p += sample(config.gap, rng)
        self.pushes_started = 0
        self.push_start_time: float | None = None  # s, when the first push began

    def on_tick(self, world: PouringWorld, skill: str, progress: float) -> None:
        if skill != self.config.skill:
            return
        t = world.time
        while self.pushes_started < len(self.pushes):
            push = self.pushes[self.pushes_started]
            if progress < push.progress:
                break
            level = push.force * np.cos(push.elevation)
            f = (
                level * np.cos(push.yaw),
                level * np.sin(push.yaw),
                push.force * np.sin(push.elevation),
            )
            world.robot.disturbances.append(ExternalForce(t, push.duration, f, ramp=push.rise_time))
            self.push_start_time = self.push_start_time if self.pushes_started else t
            self.pushes_started += 1

    def ground_truth(self, world: PouringWorld) -> bool:
        return any(f.active(world.time) for f in world.robot.disturbances)


class EmptyBottle(PouringInjector):
    """The bottle holds only ``residual_ml`` of juice (at most its sampled fill).

    Ground truth: anomalous from the start of the episode (the bottle is grasped at t = 0).

    On a retry: the bottle stays empty; a retried pour pours nothing again (expect an abort).
    """

    def __init__(self, config: EmptyBottleConfig, rng: np.random.Generator):
        self.config = config
        self.residual_ml = sample(config.residual_ml, rng)

    def initial_fill_ml(self, sampled_ml: float) -> float:
        return min(self.residual_ml, sampled_ml)

    def ground_truth(self, world: PouringWorld) -> bool:
        return True


def _min_jerk(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


class GlassMoved(PouringInjector):
    """A person slides the glass ``distance`` along ``direction_deg`` over ``duration``
    (minimum jerk), from ``progress`` of the skill on; the slide stops at the robot.

    Ground truth: anomalous from the physics step the glass starts moving on (and for the
    rest of the episode).

    On a retry: the glass is found where the person left it (the pouring world's
    ``reperceive``); it does not move again.
    """

    MOVE_BLOCK_DEPTH = 0.002  # m: how far the sliding glass may cut into the robot

    def __init__(self, config: GlassMovedConfig, rng: np.random.Generator):
        self.config = config
        self.progress = sample(config.progress, rng)
        self.distance = sample(config.distance, rng)
        self.yaw = np.radians(sample(config.direction_deg, rng))  # base frame
        self.duration = sample(config.duration, rng)
        self.move_start_time: float | None = None  # s
        self.move_blocked_t: float | None = None  # s, when a slide met the robot and stopped

    def on_tick(self, world: PouringWorld, skill: str, progress: float) -> None:
        started = self.move_start_time is not None
        if skill == self.config.skill and not started and progress >= self.progress:
            self.move_start_time = world.time

    def move_glass(self, world: PouringWorld, t: float) -> None:
        if self.move_start_time is None or t < self.move_start_time:
            return
        if self.move_blocked_t is not None:  # stopped at the robot: stays there
            return
        s = _min_jerk((t - self.move_start_time) / self.duration)
        direction = np.array((np.cos(self.yaw), np.sin(self.yaw), 0.0))
        base = world.glass_home + s * self.distance * direction
        if np.any(base != world.glass_base):
            c = world.world.client
            pb.resetBasePositionAndOrientation(
                world.glass_id, base.tolist(), (0, 0, 0, 1), physicsClientId=c
            )
            # The glass is teleported (a static body): left to the solver, a glass moved into
            # the hand would shove the arm with kilonewtons. Stop the slide where it would cut
            # into the robot (grazing it does not stop the slide).
            if self._penetration(world, world.robot.panda.body_id) > self.MOVE_BLOCK_DEPTH:
                pb.resetBasePositionAndOrientation(
                    world.glass_id, world.glass_base.tolist(), (0, 0, 0, 1), physicsClientId=c
                )
                self.move_blocked_t = t
                return
            world.glass_base = base

    @staticmethod
    def _penetration(world: PouringWorld, body: int) -> float:
        """Deepest overlap (m, >= 0) of the glass with ``body`` at their present poses."""
        points = pb.getClosestPoints(world.glass_id, body, 0.0, physicsClientId=world.world.client)
        return max((-p[8] for p in points), default=0.0)

    def ground_truth(self, world: PouringWorld) -> bool:
        return self.move_start_time is not None and world.time >= self.move_start_time


INJECTORS = {
    OvershootConfig: Overshoot,
    DrippingConfig: Dripping,
    PerturbationConfig: Perturbation,
    EmptyBottleConfig: EmptyBottle,
    GlassMovedConfig: GlassMoved,
}
