"""The liquid model of the pouring world: a scalar volume in the bottle, a weir law at the spout,
ballistic particles in flight, and absorption in the glass or as a spill. Pure numpy, no PyBullet.

Frames and symbols:
    * Bottle frame ``b``: origin on the bottle axis at the bottom of the interior's outer shell
      (the bottle's outside bottom), ``z_b`` along the axis towards the spout. The bottle is
      axisymmetric, so its fill state depends only on the tilt ``theta`` (rad), the angle between
      ``z_b`` and world up.
    * ``s(theta, V)``: height (m, along world up, measured from the bottle frame origin) of the
      free surface of ``V`` m^3 of liquid at rest in the tilted bottle. It is the ``V / dv``-th
      lowest height of a regular grid of interior points of cell volume ``dv``.
    * Spout: a circular opening of radius ``r`` (the neck's inner radius) at ``z_b = H`` (the lip).
      Its lowest point lies at height ``z_lip = H cos(theta) - r sin(theta)``; the head of liquid
      above it is ``h = s - z_lip``. Nothing flows while ``h <= 0``.
    * Flow (sharp-crested weir over a circular opening, Torricelli per horizontal strip):

          Q = C_d * integral_{-r}^{r} 2 sqrt(r^2 - eta^2) sqrt(2 g max(0, h - (r - eta) sin(theta)))
              d eta      [m^3/s]

      with ``eta`` along the opening's steepest descent; for a fully submerged, inverted opening it
      is ``C_d pi r^2 sqrt(2 g h)``; for a vertical opening with a small head, the weir law
      faster-than-``h^(3/2)`` growth of a circular weir. The liquid leaves along the spout axis
      (plus the spout's own velocity) at the critical velocity ``sqrt(2 g h / 3)`` of a free
      overfall, or the mean strip velocity once the opening is submerged.
    * Particles: each carries ``dv_p`` m^3, flies ballistically (exact under constant gravity)
      and is absorbed on its first contact: crossing the rim plane strictly inside the inner
      radius is *poured*; touching the rim, the outer wall or the table is *spilled*.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

ML = 1e-6  # m^3 per ml
GRID_CELL = 0.0025  # m, interior sampling cell: 1.6e-8 m^3 = 0.016 ml per point
TILT_STEPS = 181  # tilt table rows over [0, pi]


@dataclass(frozen=True)
class BottleGeometry:
    """A cylindrical bottle with a cylindrical neck (m). Heights from the outside bottom."""

    body_radius: float = 0.032
    body_height: float = 0.13
    neck_radius: float = 0.013
    neck_height: float = 0.06
    wall: float = 0.003

    @property
    def lip_height(self) -> float:
        return self.body_height + self.neck_height

    @property
    def inner_neck_radius(self) -> float:
        return self.neck_radius - self.wall


@dataclass(frozen=True)
class GlassGeometry:
    """An open cylindrical glass standing on its base (m). Heights from the outside bottom."""

    inner_radius: float = 0.04
    height: float = 0.10
    wall: float = 0.004
    bottom: float = 0.006

    @property
    def outer_radius(self) -> float:
        return self.inner_radius + self.wall

    @property
    def capacity(self) -> float:
        """Interior volume (m^3) up to the rim."""
        return float(np.pi * self.inner_radius**2 * (self.height - self.bottom))

    def level(self, volume: float) -> float:
        """Liquid surface height (m above the glass base) holding ``volume`` m^3."""
        return self.bottom + min(volume, self.capacity) / (np.pi * self.inner_radius**2)


def _interior_points(g: BottleGeometry) -> np.ndarray:
    """Centres of the grid cells inside the bottle's interior (N, 3), bottle frame."""
    d = GRID_CELL
    r_body, r_neck = g.body_radius - g.wall, g.inner_neck_radius
    xs = np.arange(-r_body + d / 2, r_body, d)
    zs = np.arange(g.wall + d / 2, g.lip_height, d)
    x, y, z = np.meshgrid(xs, xs, zs, indexing="ij")
    rho2 = x**2 + y**2
    inside = np.where(z < g.body_height, rho2 < r_body**2, rho2 < r_neck**2)
    return np.stack((x[inside], y[inside], z[inside]), axis=1)


@functools.lru_cache(maxsize=8)
def _fill_table(g: BottleGeometry) -> tuple[np.ndarray, float]:
    """Sorted point heights for each tilt (TILT_STEPS, N) float32, and the volume per point."""
    pts = _interior_points(g)
    tilts = np.linspace(0.0, np.pi, TILT_STEPS)
    # By symmetry tilt the bottle in its x-z plane: up in the bottle frame is (sin, 0, cos).
    heights = np.sin(tilts)[:, None] * pts[None, :, 0] + np.cos(tilts)[:, None] * pts[None, :, 2]
    return np.sort(heights, axis=1).astype(np.float32), GRID_CELL**3


class BottleLiquid:
    """Fill state and outflow of a bottle (see the module docstring for the equations).

    Args:
        geometry: Bottle dimensions.
        discharge_coefficient: ``C_d`` of the weir law (dimensionless; < 1 for the contraction
            of the stream and the air that must enter the bottle).
        gravity: |g| in m/s^2.
    """

    _GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(12)

    def __init__(self, geometry: BottleGeometry, discharge_coefficient: float, gravity: float):
        self.geometry = geometry
        self.cd = discharge_coefficient
        self.g = abs(gravity)
        self._table, self._dv = _fill_table(geometry)
        self.capacity = self._table.shape[1] * self._dv  # m^3, as the grid resolves it
        # The strips of the weir integral depend on the (fixed) geometry only: their Gauss
        # weight times width ``w_i 2 sqrt(r^2 - eta_i^2)`` and drop ``r - eta_i`` per unit
        # sin(theta), computed once instead of every liquid step (the same products).
        r = geometry.inner_neck_radius
        eta = self._GAUSS_X * r
        self._weighted_width = self._GAUSS_W * (2.0 * np.sqrt(np.maximum(r * r - eta * eta, 0.0)))
        self._strip_drop = r - eta

    def surface_height(self, tilt: float, volume: float) -> float:
        """``s(theta, V)`` in m (see the module docstring); -inf for an empty bottle."""
        n = self._table.shape[1]
        k = int(volume / self._dv)
        if k <= 0:
            return -np.inf
        k = min(k, n) - 1
        u = min(max(tilt, 0.0), np.pi) / np.pi * (TILT_STEPS - 1)
        i = min(int(u), TILT_STEPS - 2)
        w = u - i
        return float((1.0 - w) * self._table[i, k] + w * self._table[i + 1, k])

    def lip_low_height(self, tilt: float) -> float:
        """Height (m) of the lowest point of the spout opening above the bottle frame origin."""
        g = self.geometry
        # math, not numpy, on a scalar: the same values (checked on 50k angles), 10x cheaper
        return g.lip_height * math.cos(tilt) - g.inner_neck_radius * math.sin(tilt)

    def head(self, tilt: float, volume: float) -> float:
        """Head ``h`` (m) of liquid above the lowest point of the lip; <= 0 means no flow."""
        return self.surface_height(tilt, volume) - self.lip_low_height(tilt)

    def flow(self, tilt: float, volume: float) -> tuple[float, float]:
        """Outflow ``Q`` (m^3/s) and mean exit speed (m/s) at tilt ``theta`` (rad) with ``V``."""
        h = self.head(tilt, volume)
        if not h > 0.0:
            return 0.0, 0.0
        r = self.geometry.inner_neck_radius
        weighted_width = self._weighted_width
        strip_head = h - self._strip_drop * math.sin(tilt)
        speed = np.sqrt(2.0 * self.g * np.maximum(strip_head, 0.0))
        wet = strip_head > 0.0
        area_wet = float(np.sum(weighted_width * wet) * r)
        q = self.cd * float(np.sum(weighted_width * speed) * r)
        if area_wet <= 0.0:
            return 0.0, 0.0
        # The stream leaves at the critical (free-overfall) velocity sqrt(g y_c), y_c = 2 h / 3,
        # while the opening is not submerged, the mean strip velocity once it is.
        submerged = bool(wet.all())
        exit_speed = q / (self.cd * area_wet) if submerged else math.sqrt(2.0 * self.g * h / 3.0)
        return q, exit_speed


@dataclass
class Landing:
    """Particles absorbed during one :meth:`Particles.step`."""

    poured_volume: float = 0.0  # m^3 that entered the glass
    spilled_count: int = 0
    spilled_volume: float = 0.0  # m^3
    spill_points: np.ndarray | None = None  # (n, 3) base frame, where each spill touched


class Particles:
    """Liquid in flight: a fixed pool of ballistic particles (positions, velocities, volumes).

    Args:
        capacity: Most particles in flight at once (the oldest are kept; new ones wait).
        radius: Contact radius of a particle (m).
    """

    def __init__(self, capacity: int = 1024, radius: float = 0.002):
        self.radius = radius
        self.pos = np.zeros((capacity, 3))
        self.vel = np.zeros((capacity, 3))
        self.vol = np.zeros(capacity)
        self.alive = np.zeros(capacity, dtype=bool)
        # (dt, gravity, a dt, a dt^2 / 2) of the last step: the same every liquid step
        self._kick: tuple[float, float, np.ndarray, np.ndarray] | None = None

    @property
    def count(self) -> int:
        return int(np.count_nonzero(self.alive))

    def positions(self) -> np.ndarray:
        return self.pos[self.alive]

    def emit(self, pos: np.ndarray, vel: np.ndarray, volume: float) -> bool:
        """Add one particle (base frame); False if the pool is full."""
        free = np.flatnonzero(~self.alive)
        if free.size == 0:
            return False
        i = free[0]
        self.pos[i], self.vel[i], self.vol[i], self.alive[i] = pos, vel, volume, True
        return True

    def step(
        self,
        dt: float,
        gravity: float,
        glass_base: np.ndarray,
        glass: GlassGeometry,
        table_z: float,
    ) -> Landing:
        """Advance all particles by ``dt`` s and absorb those that touched something.

        Contact is tested on the straight chord of each step (the arc is exact at the ends):
        the rim plane ``z = z_base + H``, the outer wall ``rho <= r_out + r_p`` below the rim and
        the table ``z <= table_z + r_p``. The glass is taken upright at ``glass_base``.
        """
        out = Landing()
        idx = np.flatnonzero(self.alive)
        if idx.size == 0:
            return out
        p0 = self.pos[idx]
        v0 = self.vel[idx]
        kick = self._kick
        if kick is None or kick[0] != dt or kick[1] != gravity:
            acc = np.array((0.0, 0.0, gravity))
            kick = self._kick = (dt, gravity, acc * dt, 0.5 * acc * dt * dt)
        _, _, acc_dt, half_acc_dt2 = kick
        p1 = p0 + v0 * dt + half_acc_dt2
        self.vel[idx] = v0 + acc_dt
        self.pos[idx] = p1
        rp = self.radius
        rim_z = glass_base[2] + glass.height
        rel0, rel1 = p0 - glass_base, p1 - glass_base
        poured = np.zeros(idx.size, dtype=bool)
        spilled = np.zeros(idx.size, dtype=bool)
        where = p1.copy()
        crossing = (p0[:, 2] > rim_z) & (p1[:, 2] <= rim_z)
        if crossing.any():
            f = (p0[crossing, 2] - rim_z) / (p0[crossing, 2] - p1[crossing, 2])
            c = rel0[crossing] + f[:, None] * (rel1[crossing] - rel0[crossing])
            rho = np.hypot(c[:, 0], c[:, 1])
            inside = rho < glass.inner_radius - rp
            on_rim = ~inside & (rho <= glass.outer_radius + rp)
            ci = np.flatnonzero(crossing)
            poured[ci[inside]] = True
            spilled[ci[on_rim]] = True
            where[ci] = c + glass_base
        below = (p1[:, 2] <= rim_z) & ~poured & ~spilled
        rho1 = np.hypot(rel1[:, 0], rel1[:, 1])
        spilled |= below & (rho1 <= glass.outer_radius + rp)
        spilled |= ~poured & (p1[:, 2] <= table_z + rp)
        done = poured | spilled
        if done.any():
            out.poured_volume = float(np.sum(self.vol[idx[poured]]))
            out.spilled_count = int(np.count_nonzero(spilled))
            out.spilled_volume = float(np.sum(self.vol[idx[spilled]]))
            if out.spilled_count:
                out.spill_points = where[spilled]
            self.alive[idx[done]] = False
        return out
