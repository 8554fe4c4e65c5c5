"""What the monitor's camera shows of the juice in the glass (the VLM's evidence for `effect`)."""

from __future__ import annotations

import numpy as np

from robots.pouring.scene import LiquidVisuals, seen_through_glass

ML = 1e-6  # m^3


def _juice_pixels(world, visuals: LiquidVisuals, volume_ml: float) -> int:
    """Pixels of the monitor's frame that show the juice column with ``volume_ml`` in the glass."""
    visuals.update(np.zeros((0, 3)), world.glass_base, volume_ml * ML, [])
    n = int((world.robot.camera.body_mask() == visuals.column).sum())
    visuals.update(np.zeros((0, 3)), world.glass_base, 0.0, [])  # hidden again
    return n


def test_a_clear_glass_shows_its_juice_where_an_opaque_cup_hides_it(pouring):
    """170 ml (3.4 cm of juice: what a half-full bottle pours) in a clear glass shows to the
    camera, more the fuller the glass; in an opaque cup (``world.glass_clear: false``) the
    camera, looking down at about 30 degrees, sees no juice below about half the glass's
    height: the renderer has no transparency, so a half-full pour looks like an empty glass
    there."""
    world = pouring
    assert world.config.glass_clear  # the task file's glass
    rgba, glass_rgba = world.visuals.rgba, (0.75, 0.85, 0.9, 1.0)
    client, geometry, table_z = world.world.client, world.glass_geometry, world.table_z
    clear = LiquidVisuals(client, geometry, rgba, 0, 0, table_z, glass_rgba)
    cup = LiquidVisuals(client, geometry, rgba, 0, 0, table_z, None)
    seen = [_juice_pixels(world, clear, v) for v in (50.0, 170.0, 300.0)]
    assert 0 < seen[0] < seen[1] < seen[2]
    assert seen[1] >= 20  # of 80 x 80: a band the VLM can read
    assert _juice_pixels(world, cup, 170.0) == 0
    assert _juice_pixels(world, cup, 300.0) > 0  # its surface shows through the opening


def test_juice_seen_through_the_glass_differs_from_a_puddle():
    """Half the juice's colour and half the glass's: a puddle (the juice itself) stays distinct."""
    juice, glass = (1.0, 0.55, 0.05, 1.0), (0.75, 0.85, 0.9, 1.0)
    seen = seen_through_glass(juice, glass)
    np.testing.assert_allclose(seen, (0.875, 0.7, 0.475, 1.0))
