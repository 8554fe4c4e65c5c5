"""The wrist force/torque sensor: compensation, payloads and signs (base frame)."""

import numpy as np
import pybullet as pb
import pytest

from demo.bench.controller_checks import make_sim
from robots.config import SensorsConfig
from robots.disturbance import ExternalForce


def _attach_payload(sim, mass, offset=(0.0, 0.0, 0.08)):
    c, body, hand = sim.world.client, sim.panda.body_id, sim.panda.sensor_joint
    frame = pb.getLinkState(body, hand, physicsClientId=c)
    payload = pb.createMultiBody(
        mass,
        pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(0.02,) * 3, physicsClientId=c),
        -1,
        frame[4],
        physicsClientId=c,
    )
    pb.createConstraint(
        body, hand, payload, -1, pb.JOINT_FIXED, (0, 0, 0), offset, (0, 0, 0), physicsClientId=c
    )
    for link in range(-1, pb.getNumJoints(body, physicsClientId=c)):
        pb.setCollisionFilterPair(body, payload, link, -1, 0, physicsClientId=c)
    return payload


def _settle(sim, seconds=1.0):
    for _ in range(round(seconds / sim.control_period)):
        sim.step()


def test_free_air_reads_zero():
    sim = make_sim()
    _settle(sim, 0.5)
    np.testing.assert_allclose(sim.wrench()[:3], 0.0, atol=0.05)


@pytest.mark.parametrize("mass", [0.3, 0.5, 1.2])
def test_unknown_payload_reads_its_weight_downwards(mass):
    sim = make_sim()
    _attach_payload(sim, mass)
    _settle(sim)
    force = sim.wrench()[:3]
    assert force[2] == pytest.approx(-mass * 9.81, rel=0.02)
    assert np.linalg.norm(force[:2]) < 0.02 * mass * 9.81


def test_known_payload_is_compensated():
    sim = make_sim()
    _attach_payload(sim, 0.5)
    sim.sensor.set_payload(0.5, np.array((0.0, 0.0, 0.08)))
    _settle(sim)
    np.testing.assert_allclose(sim.wrench(), 0.0, atol=0.1)


def test_push_reads_as_the_applied_force():
    sim = make_sim()
    sim.disturbances = [ExternalForce(0.0, 5.0, (0.0, 15.0, 0.0), ramp=0.1)]
    _settle(sim, 1.5)
    np.testing.assert_allclose(sim.wrench()[:3], (0.0, 15.0, 0.0), atol=0.3)


def test_noise_has_the_configured_spread():
    sim = make_sim(sensors=SensorsConfig(force_noise_std=0.5))
    samples = []
    for _ in range(400):
        sim.step()
        samples.append(sim.wrench()[:3])
    assert np.std(np.asarray(samples)) == pytest.approx(0.5, rel=0.15)


def test_lowpass_reduces_noise():
    sim = make_sim(sensors=SensorsConfig(force_noise_std=0.5, lowpass_hz=20.0))
    samples = []
    for _ in range(400):
        sim.step()
        samples.append(sim.wrench()[:3])
    assert np.std(np.asarray(samples)[50:]) < 0.25


def test_a_force_bias_offsets_the_free_air_reading_by_its_newtons():
    bias = (1.4, -0.4, 1.7)  # N: a Panda's estimate at rest in franka_ros issue 404
    sim = make_sim(sensors=SensorsConfig(force_bias=bias))
    _settle(sim, 0.5)
    np.testing.assert_allclose(sim.wrench()[:3], bias, atol=0.05)
    np.testing.assert_allclose(sim.wrench()[3:], 0.0, atol=0.05)  # torques stay unbiased


def test_the_randomised_bias_is_drawn_per_episode_within_its_range_and_read_at_rest():
    from dataclasses import replace

    from demo.config.task import load_task
    from robots.box_grasping import BoxGraspingWorld
    from robots.config import RandomisationConfig

    task = load_task("box_grasping")
    world = BoxGraspingWorld(
        task.world,
        np.random.default_rng(3),
        randomisation=replace(RandomisationConfig(), wrench_bias=2.0),
    )
    bias = np.asarray(world.robot.sensor.config.force_bias)
    assert bias.shape == (3,) and np.all(np.abs(bias) <= 2.0) and np.linalg.norm(bias) > 0.1
    for _ in range(250):  # 0.5 s at rest
        world.robot.step()
    np.testing.assert_allclose(world.robot.wrench()[:3], bias, atol=0.3)  # N
