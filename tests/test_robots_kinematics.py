"""pytorch-kinematics agrees with PyBullet; IK reaches its targets."""

import numpy as np
import pytest

from demo.bench.controller_checks import make_sim
from robots.kinematics import PANDA_Q_LOWER, PANDA_Q_UPPER, PandaKinematics


@pytest.fixture(scope="module")
def kin():
    return PandaKinematics()


def test_fk_and_jacobian_agree_with_pybullet_over_100_configurations(kin):
    rng = np.random.default_rng(7)
    qs = rng.uniform(PANDA_Q_LOWER, PANDA_Q_UPPER, (100, 7))
    positions, quats = kin.forward(qs)
    jacobians = kin.jacobian(qs)
    sim = make_sim()
    for q, p_pk, quat_pk, jac_pk in zip(qs, positions, quats, jacobians, strict=True):
        sim.panda.reset(q)
        p_pb, quat_pb = sim.tcp_pose()
        assert np.abs(p_pb - p_pk).max() < 1e-6
        # q and -q are the same attitude
        assert min(np.abs(quat_pb - quat_pk).max(), np.abs(quat_pb + quat_pk).max()) < 1e-6
        jac_pb = sim.panda.jacobian(np.concatenate((q, (0.02, 0.02))))
        assert np.abs(jac_pb - jac_pk).max() < 1e-6


def test_ik_reaches_a_reachable_pose(kin):
    rng = np.random.default_rng(3)
    q_true = np.array((0.3, -0.2, 0.1, -2.0, 0.1, 1.9, 0.6))
    position, quat = kin.forward(q_true)
    result = kin.inverse(position, quat, q_true + rng.normal(0, 0.2, 7), rng=rng)
    assert result.success
    p, q = kin.forward(result.q)
    assert np.linalg.norm(p - position) < 1e-4
    assert np.all(result.q >= PANDA_Q_LOWER) and np.all(result.q <= PANDA_Q_UPPER)


def test_ik_reports_failure_for_an_unreachable_pose(kin):
    result = kin.inverse(
        np.array((2.0, 0.0, 0.5)), np.array((1.0, 0, 0, 0)), np.zeros(7), iterations=50
    )
    assert not result.success
    assert result.position_error > 0.5
