"""The juice of one pouring episode, stepped at ``liquid_hz``: outflow from the tilted bottle,
stream and drip particles, their landing in the glass, overflow and spills.

Pure numpy, like :mod:`robots.pouring.liquid` (the models it steps): the world reads the held
bottle's state from PyBullet (:class:`BottleState`) and passes where the glass stands. Volumes
in m^3, positions in m and velocities in m/s, all in the base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from robots.pouring.liquid import BottleLiquid, GlassGeometry, Particles

_DOWN = np.array((0.0, 0.0, -1.0))  # world down, base frame


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of two 3-vectors, the products and differences np.cross forms (~15 us on
    3-vectors, this ~2 us)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


class BottleState(NamedTuple):
    """The held bottle at one instant (base frame)."""

    pos: np.ndarray  # m, the grasp point on the bottle's axis (its body frame origin)
    axis: np.ndarray  # unit vector along the axis, towards the spout
    mouth: np.ndarray  # m, centre of the lip opening
    lin: np.ndarray  # m/s, velocity of the grasp point
    ang: np.ndarray  # rad/s, angular velocity


@dataclass(frozen=True)
class FlowSettings:
    """The scene's figures the liquid's flight and landing depend on.

    Attributes:
        grasp_height: m from the bottle's outside bottom up to the grasp point.
        particle_volume: m^3 carried by each particle.
        particle_radius: m, a particle's contact radius.
        gravity: m/s^2 along z (negative: down).
        table_z: m, the table top.
    """

    grasp_height: float
    particle_volume: float
    particle_radius: float
    gravity: float
    table_z: float


class LiquidFlow:
    """Where the episode's juice is: in the bottle, clinging to its outside, in flight, in the
    glass or spilled.

    Args:
        liquid: The bottle's fill and outflow model.
        glass: Glass geometry.
        volume: m^3 in the bottle at the start.
        settings: Grasp height, particles, gravity and table height.
        rng: The episode's liquid generator (particle scatter).
    """

    def __init__(
        self,
        liquid: BottleLiquid,
        glass: GlassGeometry,
        volume: float,
        settings: FlowSettings,
        rng: np.random.Generator,
    ):
        self.liquid, self.bottle, self.glass = liquid, liquid.geometry, glass
        self.grasp_height = settings.grasp_height
        self.particle_volume = settings.particle_volume
        self.gravity, self.table_z = settings.gravity, settings.table_z
        self.rng = rng
        self.particles = Particles(radius=settings.particle_radius)
        self.volume = volume  # m^3 in the bottle
        self.film = 0.0  # m^3 clinging outside the bottle (dripping)
        self._stream_acc = 0.0  # m^3 poured out, not yet emitted as a particle
        self._drip_acc = 0.0  # m^3 dripped off the film, not yet emitted as a particle
        self.glass_volume = 0.0
        self.poured_volume = 0.0
        self.spilled_count = 0
        self.spilled_volume = 0.0
        self.spill_points: list[np.ndarray] = []  # on the table, one per spilled particle
        self.first_spill_time: float | None = None
        self.flow_rate = 0.0  # m^3/s out of the bottle in the last step
        self.flow_end_t: float | None = None  # s, last liquid step with outflow
        self.tilt = 0.0  # rad, bottle axis from world up

    @property
    def held_volume(self) -> float:
        """m^3 the bottle carries: inside, as outside film, and poured but not yet emitted."""
        held = self.volume + self.film + self._stream_acc
        held += self._drip_acc
        return held

    def step(
        self,
        dt: float,
        t: float,
        bottle: BottleState,
        glass_base: np.ndarray,
        film_fraction: float,
        film_drain_time: float,
    ) -> None:
        """Advance by ``dt`` s to sim time ``t`` (s) with the glass standing at ``glass_base``;
        ``film_fraction`` of the outflow clings to the bottle and drips off with time constant
        ``film_drain_time`` (s)."""
        pos, axis, lip, lin, ang = bottle
        # numpy's arccos (math.acos can differ in the last bit); min/max: np.clip on a scalar
        # costs ~5 us
        self.tilt = float(np.arccos(min(max(float(axis[2]), -1.0), 1.0)))
        down = _DOWN + axis[2] * axis  # -up projected on the lip plane
        norm = math.sqrt(down @ down)  # what np.linalg.norm computes, without its overhead
        down = down / norm if norm > 1e-9 else np.zeros(3)
        q, speed = self.liquid.flow(self.tilt, self.volume) if self.volume > 0 else (0.0, 0.0)
        out = min(q * dt, self.volume)
        self.volume -= out
        self.flow_rate = out / dt
        if out > 0.0:
            self.flow_end_t = t
        if film_fraction:
            self.film += film_fraction * out
            out *= 1.0 - film_fraction
        self._stream_acc += out
        rng = self.rng
        if self._stream_acc >= self.particle_volume:
            spout = lip + down * self.bottle.inner_neck_radius
            v_spout = lin + _cross(ang, spout - pos)
            while self._stream_acc >= self.particle_volume:
                self._stream_acc -= self.particle_volume
                p = spout + axis * 0.002 + rng.uniform(-0.002, 0.002, 3)
                v = v_spout + axis * speed * rng.uniform(0.95, 1.05)
                self.particles.emit(p, v, self.particle_volume)
        if self.film > 0.0:
            drip = self.film * min(1.0, dt / film_drain_time)
            self.film -= drip
            self._drip_acc += drip
            if self._drip_acc >= self.particle_volume:
                g = self.bottle
                lip_out = lip + down * g.neck_radius
                bottom = pos - axis * self.grasp_height + down * g.body_radius
                point = lip_out if lip_out[2] < bottom[2] else bottom
                v_point = lin + _cross(ang, point - pos)
                while self._drip_acc >= self.particle_volume:
                    self._drip_acc -= self.particle_volume
                    p = point + np.array((0.0, 0.0, -0.003)) + rng.uniform(-0.001, 0.001, 3)
                    self.particles.emit(p, v_point.copy(), self.particle_volume)
        self._land(dt, t, glass_base)

    def _land(self, dt: float, t: float, glass_base: np.ndarray) -> None:
        """Fly the particles; fill the glass with those that entered it, spill the others."""
        landing = self.particles.step(dt, self.gravity, glass_base, self.glass, self.table_z)
        self.glass_volume += landing.poured_volume
        self.poured_volume += landing.poured_volume
        excess = self.glass_volume - self.glass.capacity
        if excess > 0.0:  # overflow runs down the outside of the glass
            self.glass_volume -= excess
            self.poured_volume -= excess
            n = max(1, round(excess / self.particle_volume))
            foot = glass_base + np.array((self.glass.outer_radius + 0.01, 0, 0))
            self._record_spill(t, n, excess, np.repeat(foot[None], n, axis=0), glass_base)
        if landing.spilled_count:
            self._record_spill(
                t, landing.spilled_count, landing.spilled_volume, landing.spill_points, glass_base
            )

    def _record_spill(
        self, t: float, n: int, volume: float, points: np.ndarray, glass_base: np.ndarray
    ) -> None:
        if self.first_spill_time is None:
            self.first_spill_time = t
        self.spilled_count += n
        self.spilled_volume += volume
        g = self.glass
        for p in points:
            rel = p[:2] - glass_base[:2]
            rho = float(np.hypot(*rel))
            if rho < g.outer_radius + 0.012:  # liquid on the rim or wall runs down to the foot
                rel = rel / max(rho, 1e-9) * (g.outer_radius + 0.012)
            self.spill_points.append(np.array((*(glass_base[:2] + rel), self.table_z)))
