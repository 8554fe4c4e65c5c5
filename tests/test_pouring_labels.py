"""The pouring world's VLM training labels for a spill: ``unsatisfied`` only where the camera's
frame shows the puddle, no label where the glass hides it (:mod:`robots.pouring.labels`)."""

from __future__ import annotations

import numpy as np
import pytest

from demo.config.scenario import load_scenario
from demo.config.task import load_task
from robots.pouring import PouringWorld
from robots.pouring.labels import LABEL_SPILL_PIXELS, vlm_label
from robots.pouring.liquid import ML

SCENARIO = "scenarios/pouring/nominal.yaml"


@pytest.fixture(scope="module")
def world():
    task = load_task("pouring")
    camera = load_scenario(SCENARIO).camera
    w = PouringWorld(task.world, np.random.default_rng(0), camera=camera)
    yield w
    w.close()


def spill_at(world: PouringWorld, offset_toward_camera: float) -> None:
    """One spilled particle on the table, ``offset_toward_camera`` m from the glass axis along
    the table-plane direction to the camera (negative: behind the glass, as the camera sees it)."""
    eye = np.asarray(world.robot.camera.config.eye, float)
    toward = eye[:2] - world.glass_base[:2]
    toward /= np.linalg.norm(toward)
    world.flow.spilled_count = 1
    world.flow.spilled_volume = 0.03 * ML
    xy = world.glass_base[:2] + offset_toward_camera * toward
    world.flow.spill_points = [np.array((*xy, world.table_z))]
    world.visuals._shown_puddle = 0  # the marker is placed again for this spill point
    world.before_render()


def test_a_spill_in_front_of_the_glass_shows_and_is_labelled_unsatisfied(world):
    spill_at(world, 0.09)  # 9 cm in front of the glass axis, 4.5 cm in front of its wall
    assert world.spill_pixels() >= LABEL_SPILL_PIXELS
    assert vlm_label(world, "approach", 0.5) == "unsatisfied"


def test_a_spill_the_glass_hides_leaves_the_frame_unlabelled(world):
    # 5.5 cm behind the axis: the 10 cm glass stands between it and a camera 32 deg above it.
    spill_at(world, -0.055)
    assert world.spill_pixels() < LABEL_SPILL_PIXELS
    assert vlm_label(world, "approach", 0.5) is None


def test_a_spill_hidden_from_the_monitor_camera_is_labelled_for_a_camera_that_sees_it(world):
    """An extra training view is labelled for what its own frame shows: the puddle the glass
    hides from the monitor's camera is in sight of a camera that looks from behind the glass."""
    spill_at(world, -0.055)
    monitor = world.robot.camera
    behind = 2.0 * world.glass_base - monitor.eye  # mirrored through the glass, same height
    behind[2] = monitor.eye[2]
    camera = monitor.moved(behind - monitor.eye, np.zeros(3), np.zeros(3))
    assert world.spill_pixels() < LABEL_SPILL_PIXELS
    assert world.spill_pixels(camera) >= LABEL_SPILL_PIXELS
    assert vlm_label(world, "approach", 0.5) is None
    assert vlm_label(world, "approach", 0.5, camera) == "unsatisfied"


def test_without_a_spill_no_pixel_counts(world):
    world.flow.spilled_count = 0
    world.flow.spill_points = []
    assert world.spill_pixels() == 0
    assert vlm_label(world, "approach", 0.0) == "pre"


def test_a_moved_glass_is_judged_by_the_aim_not_by_where_it_stood(world, monkeypatch):
    """A glass slid 6 cm is a scene like any other while the bottle stands upright (a frame
    cannot show where it stood); the pour is ``unsatisfied`` once the bottle tilts with its
    mouth past the glass."""
    from robots.pouring import labels

    world.flow.spilled_count = 0
    world.flow.spill_points = []
    monkeypatch.setattr(world, "glass_base", world.glass_home + (0.06, 0.0, 0.0))
    assert vlm_label(world, "approach", 0.0) == "pre"
    assert vlm_label(world, "pour", 0.1) == "pre"  # upright: the aim is not judged yet
    monkeypatch.setattr(world.flow, "tilt", np.radians(60.0))
    monkeypatch.setattr(labels, "mouth_offset", lambda _: (0.03, 0.0))  # 3 cm past the axis
    assert vlm_label(world, "pour", 0.5) == "unsatisfied"
    monkeypatch.setattr(labels, "mouth_offset", lambda _: (-0.04, 0.01))  # over the near side
    assert vlm_label(world, "pour", 0.5) == "pre"


def pour_with_overshoot(distance: float, seed: int = 0) -> tuple[float, float]:
    """The mouth's most forward offset along the pour (m, ``mouth_offset``) while the bottle
    is tilted 45 deg or more, and the spilled juice (ml), for a pour target ``distance`` m
    beyond the glass along the pour direction (the task's reference motion, the nominal
    scenario's randomisation: a bottle 75-85 % full)."""
    from robots.pouring import OvershootConfig
    from robots.pouring.labels import LABEL_AIM_TILT_DEG, mouth_offset
    from tests.test_pouring_world import run_reference

    task = load_task("pouring")
    scenario = load_scenario(SCENARIO)
    anomaly = OvershootConfig(distance=(distance, distance), direction_deg=(90.0, 90.0))
    world = PouringWorld(
        task.world,
        np.random.default_rng(seed),
        anomaly=anomaly,
        randomisation=scenario.randomisation,
        rates=scenario.rates,
    )
    along = [-1.0]

    def track(w: PouringWorld, skill: str, progress: float) -> None:
        if skill == "pour" and np.degrees(w.flow.tilt) >= LABEL_AIM_TILT_DEG:
            along[0] = max(along[0], mouth_offset(w)[0])

    with world:
        run_reference(world, task.skills, on_tick=track)
        return along[0], world.flow.spilled_volume / ML


@pytest.mark.slow
def test_spilling_starts_where_the_mouth_comes_within_1_5_cm_of_the_glass_axis():
    from robots.pouring.labels import SPILL_ONSET_ALONG

    limit = SPILL_ONSET_ALONG
    along, spilled = pour_with_overshoot(0.01)
    assert spilled == 0.0 and along < limit  # 1 cm beyond: all juice in the glass
    along, spilled = pour_with_overshoot(0.02)
    assert spilled > 10.0 and along > limit  # 2 cm beyond: tens of ml on the table
