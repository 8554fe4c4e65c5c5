"""Demonstrations on the fake robot: variability is real, DMPs learned from them generalise."""

import numpy as np

from skills.demonstration import NO_VARIABILITY, Variability, perform_reference
from skills.dmp import CartesianDMP
from skills.fake_robot import FakeRobot
from skills.library import Keyframe, SkillDefinition

OBJECT = (np.array((0.5, 0.0, 0.0)), np.array((0.0, 0.0, 0.0, 1.0)))
SKILLS = [
    SkillDefinition(
        id="above",
        description="go above",
        object="target",
        keyframes=(Keyframe(1.0, (0.0, 0.0, 0.25)),),
    ),
    SkillDefinition(
        id="down",
        description="go down",
        object="target",
        keyframes=(Keyframe(0.6, (0.0, 0.0, 0.15)), Keyframe(1.2, (0.02, 0.0, 0.1))),
    ),
]


def _robot(obj=OBJECT):
    return FakeRobot(
        position=np.array((0.4, 0.0, 0.4)),
        orientation=np.array((1.0, 0, 0, 0)),
        objects={"target": obj},
    )


def test_records_every_skill_with_ticks_at_the_monitor_rate():
    records = perform_reference(
        _robot(), SKILLS, np.random.default_rng(0), NO_VARIABILITY, settle_time=0.5
    )
    assert [r.skill for r in records] == ["above", "down"]
    assert len(records[0].features["pos_rel"]) == 20  # 1.0 s at 20 Hz
    assert len(records[1].features["pos_rel"]) == round((1.2 + 0.5) / 0.05)
    assert records[1].features["progress"][-1, 0] == 1.0
    np.testing.assert_allclose(records[1].features["pos_rel"][-1], (0.02, 0.0, 0.1), atol=2e-3)


def test_variability_changes_timing_and_path_by_bounded_amounts():
    a = perform_reference(_robot(), SKILLS, np.random.default_rng(1), Variability())
    b = perform_reference(_robot(), SKILLS, np.random.default_rng(2), Variability())
    dur_a, dur_b = a[0].times[-1], b[0].times[-1]
    assert dur_a != dur_b
    for d in (dur_a, dur_b):
        assert 0.85 - 1e-9 <= d <= 1.15 + 0.3 * 1 + 1e-9
    end_a, end_b = a[0].positions[-1], b[0].positions[-1]
    assert 0.0 < np.linalg.norm(end_a - end_b) < 0.03


def test_same_seed_same_demonstration():
    a = perform_reference(_robot(), SKILLS, np.random.default_rng(5), Variability())
    b = perform_reference(_robot(), SKILLS, np.random.default_rng(5), Variability())
    np.testing.assert_array_equal(a[1].positions, b[1].positions)


def test_dmp_from_demonstrations_follows_a_moved_object():
    rng = np.random.default_rng(3)
    demos, poses = [], []
    for _ in range(4):
        rec = perform_reference(_robot(), SKILLS[:1], rng, Variability())[0]
        demos.append(rec.demonstration())
        poses.append(rec.object_pose)
    dmp = CartesianDMP().fit(demos, object_poses=poses)
    moved = (OBJECT[0] + np.array((0.05, -0.04, 0.0)), OBJECT[1])
    dmp.reset(start_pose=(np.array((0.4, 0.0, 0.4)), np.array((1.0, 0, 0, 0))), object_pose=moved)
    for _ in range(300):
        p, *_ = dmp.step(0.01)
    np.testing.assert_allclose(p, moved[0] + np.array((0.0, 0.0, 0.25)), atol=5e-3)


def _sample_one(motion, t):
    """The reference motion at one time, written out segment by segment (the test's oracle)."""
    from skills.quaternion import quat_error, quat_from_rotvec, quat_multiply

    pts = motion.waypoints
    if t >= motion.duration:
        return pts[-1].position, pts[-1].quaternion, np.zeros(6)
    i = 1
    while pts[i].t <= t:
        i += 1
    a, b = pts[i - 1], pts[i]
    span = b.t - a.t
    u = min(max((t - a.t) / span, 0.0), 1.0)
    h, dh = 10 * u**3 - 15 * u**4 + 6 * u**5, 30 * u**2 - 60 * u**3 + 30 * u**4
    rotvec = quat_error(b.quaternion, a.quaternion)
    position = a.position + (b.position - a.position) * h
    quaternion = quat_multiply(quat_from_rotvec(rotvec * h), a.quaternion)
    twist = np.concatenate(((b.position - a.position) * dh / span, rotvec * dh / span))
    return position, quaternion, twist


def test_batched_sampling_equals_step_by_step():
    from skills.keyframes import ReferenceMotion

    keys = [(k.t, np.array(k.position), k.quaternion()) for k in SKILLS[1].keyframes]
    motion = ReferenceMotion.from_keyframes(
        (np.array((0.4, 0.0, 0.4)), np.array((1.0, 0, 0, 0))), keys, OBJECT
    )
    times = np.linspace(0.0, motion.duration + 0.2, 57)
    p, q, tw = motion.sample_many(times)
    for i, t in enumerate(times):
        p1, q1, tw1 = _sample_one(motion, t)
        np.testing.assert_allclose(p[i], p1, atol=1e-12)
        np.testing.assert_allclose(q[i], q1, atol=1e-12)
        np.testing.assert_allclose(tw[i], tw1, atol=1e-12)


def test_force_change_is_measured_from_each_skills_first_tick():
    """A held load that lightens by 1 N/s: each skill's force_change starts at 0 N and grows
    with the time since that skill began, as the executor measures it."""
    robot = _robot()
    robot.force_field = lambda t, x: np.array((0.0, 0.0, -5.0 + t))
    records = perform_reference(robot, SKILLS, np.random.default_rng(0), NO_VARIABILITY)
    for record in records:
        force, change = record.features["force"], record.features["force_change"]
        np.testing.assert_allclose(change[0], 0.0, atol=1e-12)
        np.testing.assert_allclose(change, force - force[0], atol=1e-12)
        assert change[-1, 2] > 0.5  # lighter by the skill's duration
        # the weight each skill began with: 5 N less the 1 N/s its load lost before it
        weight = record.features["held_weight"]
        assert weight.shape == (len(force), 1)
        np.testing.assert_allclose(weight, -force[0, 2], atol=1e-12)
    first, second = (r.features["held_weight"][0, 0] for r in records[:2])
    assert first - second > 0.5  # the second skill began later, with a lighter load
