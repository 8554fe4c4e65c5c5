"""The camera's kept scenery background: frames equal to one render of the whole scene."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from robots.world import TABLE_RGBA

TABLE_RGB = np.array(TABLE_RGBA[:3]) * 255  # the table's colour, as 8-bit


def _frames(world) -> tuple[np.ndarray, np.ndarray]:
    camera = world.robot.camera
    return camera.render(), camera.whole_scene().render()


def _disc(client: int, position: tuple[float, float, float], rgba) -> int:
    visual = pb.createVisualShape(
        pb.GEOM_CYLINDER, radius=0.04, length=0.002, rgbaColor=rgba, physicsClientId=client
    )
    return pb.createMultiBody(0.0, -1, visual, position, physicsClientId=client)


def test_frames_equal_the_whole_scene_as_the_arm_moves(pouring):
    """Arm postures in front of the table: every pixel as one render of the whole scene, the
    arm drawn over the table and the table over what it hides."""
    robot = pouring.robot
    q0 = np.asarray(robot.panda.config.initial_q, float)
    table_pixels = []
    for dq in (
        [0, 0, 0, 0, 0, 0, 0],
        [0.4, 0.5, 0, 0.3, 0, 0.4, 0],
        [-0.5, 0.8, 0.2, 0.6, 0, 0, 1],
    ):
        robot.panda.reset(q0 + np.asarray(dq, float))
        kept, whole = _frames(pouring)
        np.testing.assert_array_equal(kept, whole)
        table_pixels.append(int((np.abs(kept - TABLE_RGB).max(-1) < 40).sum()))
    robot.panda.reset(q0)
    # the test shows something: the table fills part of the picture and the arm changes it
    assert min(table_pixels) > 0.1 * kept.shape[0] * kept.shape[1]
    assert len(set(table_pixels)) > 1


def test_bodies_on_and_in_the_table_are_drawn_as_in_one_render(pouring):
    """A 2 mm disc lying 1 mm above the table top (a puddle) shows; one sunk halfway into the
    table shows only above it; the whole scene looks as it did before the
    scenery was hidden and shown again for many frames."""
    c = pouring.world.client
    top = pouring.world.config.table_height
    glass = pouring.robot.object_pose("glass")[0]
    before, _ = _frames(pouring)
    bodies = [
        _disc(c, (glass[0] - 0.08, glass[1], top + 0.002), (0.9, 0.5, 0.0, 1.0)),
        _disc(c, (glass[0] + 0.08, glass[1], top), (0.0, 0.8, 0.2, 1.0)),
    ]
    try:
        kept, whole = _frames(pouring)
        np.testing.assert_array_equal(kept, whole)
        assert (kept != before).any(-1).sum() > 20  # the discs are in the picture
    finally:
        for body in bodies:  # transparent: the renderer skips them (removeBody would
            # renumber the renderer's instances, which is not what this test is about)
            pb.changeVisualShape(body, -1, rgbaColor=(0, 0, 0, 0), physicsClientId=c)
    np.testing.assert_array_equal(_frames(pouring)[0], before)


def test_a_recoloured_table_redraws_the_background(pouring):
    c, table = pouring.world.client, pouring.world.table_id
    before, _ = _frames(pouring)
    pb.changeVisualShape(table, -1, rgbaColor=(0.2, 0.3, 0.7, 1.0), physicsClientId=c)
    try:
        kept, whole = _frames(pouring)
        np.testing.assert_array_equal(kept, whole)
        assert (kept != before).any(-1).sum() > 0.1 * kept.shape[0] * kept.shape[1]
    finally:
        pb.changeVisualShape(table, -1, rgbaColor=TABLE_RGBA, physicsClientId=c)
    np.testing.assert_array_equal(_frames(pouring)[0], before)


def test_a_world_without_scenery_renders_the_whole_scene(pouring):
    camera = pouring.robot.camera.whole_scene()
    assert camera.scenery is None
    assert camera.render().shape == (camera.config.height, camera.config.width, 3)


def test_a_frame_is_the_renderers_rgb_bytes_with_the_scenery_where_it_is_nearer(pouring):
    """The frame made with OpenCV (the alpha channel dropped, the background copied in by mask)
    is what plain numpy indexing makes of PyBullet's own output, byte for byte, in both the
    whole-scene and the kept-scenery paths."""
    robot = pouring.robot
    camera = robot.camera
    q0 = np.asarray(robot.panda.config.initial_q, float)
    robot.panda.reset(q0 + np.array([0.4, 0.5, 0, 0.3, 0, 0.4, 0]))
    h, w = camera.config.height, camera.config.width
    _, _, rgba, depth, _ = camera._capture(pb.ER_NO_SEGMENTATION_MASK, camera.client)
    whole = camera.whole_scene().render()
    np.testing.assert_array_equal(whole, np.reshape(rgba, (h, w, 4))[:, :, :3])
    assert whole.flags.c_contiguous and whole.flags.writeable

    kept = camera.render()
    _, background, background_depth = camera._background
    c = camera.client
    shapes = [(b, pb.getVisualShapeData(b, physicsClientId=c)[0][7]) for b in camera.scenery.bodies]
    for body, colour in shapes:  # the frame's own render: the scenery hidden
        pb.changeVisualShape(body, -1, rgbaColor=(*colour[:3], 0.0), physicsClientId=c)
    _, _, rgba, depth, _ = camera._capture(pb.ER_NO_SEGMENTATION_MASK, c)
    for body, colour in shapes:
        pb.changeVisualShape(body, -1, rgbaColor=colour, physicsClientId=c)
    expected = np.reshape(rgba, (h, w, 4))[:, :, :3].copy()
    behind = np.reshape(depth, (h, w)) >= background_depth
    expected[behind] = background[behind]
    robot.panda.reset(q0)
    assert 0 < behind.sum() < behind.size  # both sources show in the frame
    np.testing.assert_array_equal(kept, expected)


def test_hiding_the_scenery_for_frames_leaves_the_scene_as_it_was(pouring):
    """The floor and the table get their own colours (and the floor its texture) back after
    every frame: the whole scene after 20 frames is the whole scene before them."""
    whole = pouring.robot.camera.whole_scene()
    before = whole.render()
    for _ in range(20):
        pouring.robot.camera.render()
    np.testing.assert_array_equal(whole.render(), before)


def test_a_moved_camera_draws_the_scene_from_its_own_pose(pouring):
    camera = pouring.robot.camera
    zero = np.zeros(3)
    np.testing.assert_array_equal(camera.moved(zero, zero, zero).render(), camera.render())
    shift = np.array([0.0, 0.03, 0.02])
    moved = camera.moved(shift, zero, zero)
    np.testing.assert_allclose(moved.eye, camera.eye + shift)
    np.testing.assert_allclose(moved.target, camera.target)
    assert (moved.render() != camera.render()).any(-1).mean() > 0.05
    np.testing.assert_array_equal(moved.render(), moved.whole_scene().render())


def test_extra_training_views_move_within_their_jitter(pouring):
    from demo.config.task import ExtraViews
    from demo.training.collect import moved_camera

    camera = pouring.robot.camera
    views = ExtraViews(count=1, eye_jitter=0.02, target_jitter=0.01, light_jitter=0.4)
    rng = np.random.default_rng(0)
    moved = [moved_camera(camera, views, rng) for _ in range(50)]
    eye = np.array([m.eye - camera.eye for m in moved])
    target = np.array([m.target - camera.target for m in moved])
    light = np.array([np.subtract(m.light_direction, camera.light_direction) for m in moved])
    for shifts, jitter in ((eye, 0.02), (target, 0.01), (light, 0.4)):
        assert np.abs(shifts).max() <= jitter
        assert np.abs(shifts).max() > 0.8 * jitter  # spread over the range, not stuck at 0
