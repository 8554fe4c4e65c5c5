"""The pouring world's liquid model without a simulator: fill, weir flow, particle landings."""

import numpy as np
import pytest

from robots.pouring.liquid import BottleGeometry, BottleLiquid, GlassGeometry, Particles

G = -9.81


@pytest.fixture(scope="module")
def liquid() -> BottleLiquid:
    return BottleLiquid(BottleGeometry(), 0.35, G)


def test_capacity_matches_the_cylinders(liquid):
    g = BottleGeometry()
    body = np.pi * (g.body_radius - g.wall) ** 2 * (g.body_height - g.wall)
    neck = np.pi * g.inner_neck_radius**2 * g.neck_height
    assert liquid.capacity == pytest.approx(body + neck, rel=0.03)


@pytest.mark.parametrize("fill", [0.3, 0.55, 0.75])
def test_nothing_flows_below_the_lip_tilt_and_flow_grows_with_tilt(liquid, fill):
    volume = fill * liquid.capacity
    tilts = np.radians(np.arange(0.0, 140.0, 1.0))
    flows = np.array([liquid.flow(t, volume)[0] for t in tilts])
    heads = np.array([liquid.head(t, volume) for t in tilts])
    onset = int(np.argmax(heads > 0.0))
    assert onset > 45, "a bottle filled below its neck must not pour before 45 deg"
    assert np.all(flows[:onset] == 0.0)
    assert np.all(flows[onset + 1 :] > 0.0)
    # Monotone growth over the first 20 deg after onset (the head grows with the tilt).
    assert np.all(np.diff(flows[onset : onset + 20]) > 0.0)


def test_fuller_bottle_pours_earlier(liquid):
    def onset(fill: float) -> float:
        v = fill * liquid.capacity
        return next(t for t in np.radians(np.arange(0, 180, 0.5)) if liquid.head(t, v) > 0)

    assert onset(0.8) < onset(0.5) < onset(0.2)


def test_inverted_submerged_opening_follows_torricelli(liquid):
    volume = 0.5 * liquid.capacity
    h = liquid.head(np.pi, volume)
    q, _ = liquid.flow(np.pi, volume)
    r = BottleGeometry().inner_neck_radius
    assert q == pytest.approx(0.35 * np.pi * r**2 * np.sqrt(2 * 9.81 * h), rel=0.01)


def test_particles_are_poured_inside_and_spilled_on_rim_wall_or_table():
    glass = GlassGeometry()
    base = np.array((0.5, 0.0, 0.0))
    p = Particles(radius=0.002)
    above = base[2] + glass.height + 0.05
    p.emit(np.array((0.5, 0.0, above)), np.zeros(3), 1e-6)  # falls into the glass
    p.emit(np.array((0.5, glass.inner_radius + 0.002, above)), np.zeros(3), 1e-6)  # rim
    p.emit(np.array((0.5, 0.2, above)), np.zeros(3), 1e-6)  # table
    p.emit(np.array((0.5, 0.2, 0.05)), np.array((0.0, -3.0, 0.0)), 1e-6)  # outer wall
    poured = spilled = 0.0
    for _ in range(200):
        landing = p.step(0.004, G, base, glass, 0.0)
        poured += landing.poured_volume
        spilled += landing.spilled_count
    assert poured == pytest.approx(1e-6)
    assert spilled == 3
    assert p.count == 0
