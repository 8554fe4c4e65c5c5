"""Cartesian impedance control of the simulated Panda, with physical tolerances."""

import numpy as np
import pytest

from demo.bench.controller_checks import compliance, make_sim, static_hold, track_minimum_jerk
from robots.config import ControllerConfig, RatesConfig
from robots.impedance import orientation_error


def test_static_hold_within_1mm_and_10mrad_for_5s():
    sim = make_sim()
    # Start away from the setpoint so holding is not trivially satisfied by doing nothing.
    result = static_hold(sim, duration=5.0)
    assert result.max_position_error < 1e-3
    assert result.max_orientation_error < 0.01


def test_holds_a_displaced_setpoint_after_settling():
    sim = make_sim()
    p0, q0 = sim.tcp_pose()
    sim.command(p0 + np.array((0.0, 0.0, 0.05)), q0)
    for _ in range(1500):
        sim.step()
    p, _ = sim.tcp_pose()
    assert np.linalg.norm(p - (p0 + np.array((0.0, 0.0, 0.05)))) < 1e-3


def test_tracks_minimum_jerk_move_of_30cm_in_1_5s():
    result = track_minimum_jerk(make_sim(), displacement=(0.0, 0.3, 0.0), duration=1.5)
    assert result.rms_error <= 5e-3
    assert result.max_error <= 10e-3
    assert result.final_error <= 1e-3


def test_compliance_displacement_is_force_over_stiffness_and_returns():
    result = compliance(make_sim(), force=20.0)
    assert result.displacement == pytest.approx(result.expected, rel=0.15)
    assert result.residual_after_release < 2e-3


def test_stiffer_gains_halve_the_displacement():
    soft = compliance(make_sim(ControllerConfig(stiffness=(1000.0,) * 3 + (100.0,) * 3)))
    stiff = compliance(make_sim(ControllerConfig(stiffness=(2000.0,) * 3 + (100.0,) * 3)))
    assert stiff.displacement == pytest.approx(soft.displacement / 2, rel=0.1)


def test_control_slower_than_physics_still_tracks():
    sim = make_sim(rates=RatesConfig(physics_hz=1000.0, control_hz=500.0, monitor_hz=20.0))
    result = track_minimum_jerk(sim)
    assert result.rms_error <= 5e-3


def test_torque_limits_are_enforced():
    sim = make_sim()
    p0, q0 = sim.tcp_pose()
    sim.command(p0 + np.array((0.5, 0.5, 0.5)), q0)  # a huge error asks for huge torques
    for _ in range(50):
        sim.step()
        assert np.all(np.abs(sim.last_torque) <= np.asarray(sim.panda.torque_limits) + 1e-9)


def test_torque_rate_limit_bounds_the_change_per_step():
    sim = make_sim()
    p0, q0 = sim.tcp_pose()
    previous = sim.last_torque.copy()
    sim.command(p0 + np.array((0.2, 0.0, 0.0)), q0)
    limit = sim.panda.config.torque_rate_limit * sim.control_period
    for _ in range(20):
        sim.step()
        assert np.all(np.abs(sim.last_torque - previous) <= limit + 1e-9)
        previous = sim.last_torque.copy()


def test_tcp_reading_is_shared_between_steps_only_while_the_state_is_unchanged():
    sim = make_sim()
    sim.hold_current_pose()
    sim.step()
    pose = sim.tcp_pose()
    assert pose[0] is sim.tcp_pose()[0]  # one PyBullet query per physics state
    assert all(np.array_equal(a, b) for a, b in zip(pose, sim.panda.tcp_state(), strict=False))
    with pytest.raises(ValueError):
        pose[0][0] += 1.0  # shared, so read-only
    sim.world.step()  # physics outside PandaSim.step: a fresh reading
    assert np.array_equal(sim.tcp_pose()[0], sim.panda.tcp_state()[0])
    sim.step()
    q = np.asarray(sim.panda.config.initial_q) + 0.1
    sim.panda.reset(q)  # a teleport between steps: a fresh reading as well
    assert np.array_equal(sim.tcp_pose()[0], sim.panda.tcp_state()[0])
    assert not np.array_equal(sim.tcp_pose()[0], pose[0])


def test_orientation_error_is_the_rotation_vector():
    half = np.pi / 8
    q_d = np.array((0.0, 0.0, np.sin(half), np.cos(half)))  # 45 deg about z
    q = np.array((0.0, 0.0, 0.0, 1.0))
    np.testing.assert_allclose(orientation_error(q_d, q), (0.0, 0.0, np.pi / 4), atol=1e-12)
    # The double cover: -q_d is the same attitude and gives the same (short) error.
    np.testing.assert_allclose(orientation_error(-q_d, q), (0.0, 0.0, np.pi / 4), atol=1e-12)


def test_rotation_setpoint_is_reached():
    sim = make_sim()
    p0, q0 = sim.tcp_pose()
    half = 0.2
    q_turn = np.array((0.0, 0.0, np.sin(half), np.cos(half)))
    x1, y1, z1, w1 = q_turn
    x2, y2, z2, w2 = q0
    q_d = np.array(
        (
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        )
    )
    sim.command(p0, q_d)
    for _ in range(2000):
        sim.step()
    assert np.linalg.norm(orientation_error(q_d, sim.tcp_pose()[1])) < 0.01


def _numpy_torques(controller, q_all, dq_all, pose, twist, pose_d, twist_d, refresh):
    """The control law as plain numpy expressions, which the optimised float code reproduces:
    the two must agree bit for bit."""
    from robots.impedance import _LAMBDA_REGULARISATION

    panda, config = controller.panda, controller.config
    if refresh:
        jac = panda.jacobian(q_all)
        m_inv_jt = np.linalg.solve(panda.mass_matrix(q_all), jac.T)
        lam = np.linalg.inv(jac @ m_inv_jt + _LAMBDA_REGULARISATION)
        damping = 2.0 * config.damping_ratio * np.sqrt(controller.stiffness * np.diag(lam))
        _numpy_torques.state = jac, m_inv_jt, lam, damping
    jac, m_inv_jt, lam, damping = _numpy_torques.state
    error = np.concatenate((pose_d[0] - pose[0], orientation_error(pose_d[1], pose[1])))
    wrench = controller.stiffness * error + damping * (twist_d - twist)
    if _numpy_torques.prev is not None:
        wrench += lam @ ((twist_d - _numpy_torques.prev) / controller.dt)
    _numpy_torques.prev = twist_d
    q, dq = q_all[:7], dq_all[:7]
    posture = config.nullspace_stiffness * (controller.q_posture - q)
    posture -= config.nullspace_damping * dq
    wrench -= lam @ (m_inv_jt.T @ posture)
    return jac.T @ wrench + posture + panda.bias_torques(q_all, dq_all)


def test_float_control_law_equals_the_numpy_expressions_bit_for_bit():
    from demo.bench.controller_checks import minimum_jerk

    sim = make_sim()
    controller = sim.controller
    p0, q0 = sim.tcp_pose()
    _numpy_torques.prev = None
    for i in range(60):
        pd, vd = minimum_jerk(p0, p0 + np.array((0.05, 0.1, -0.05)), 0.05, (i + 1) * 1e-3)
        twist_d = np.concatenate((vd, (0.0, 0.1, 0.0)))
        q_all, dq_all = sim.panda.joint_state()
        pose, twist = sim.tcp_pose(), sim.tcp_twist()
        refresh = controller._steps_since_inertia % controller.config.inertia_update_steps == 0
        fast = controller.torques(q_all, dq_all, pose, twist, (pd, q0), twist_d)
        slow = _numpy_torques(controller, q_all, dq_all, pose, twist, (pd, q0), twist_d, refresh)
        assert np.array_equal(fast, slow), i
        sim.panda.apply_torque(fast)
        sim.world.step()


def test_torque_clip_is_numpy_minimum_of_maximum_nans_included():
    from robots.panda import _clip

    nan = float("nan")
    cases = [(1.0, 0.0, 2.0), (-1.0, 0.0, 2.0), (3.0, 0.0, 2.0), (nan, 0.0, 1.0)]
    cases += [(0.5, nan, 1.0), (0.5, 0.0, nan), (-0.0, 0.0, 1.0), (0.0, -0.0, 1.0)]
    cases += [(0.0, -1.0, -0.0), (-0.0, -1.0, 0.0), (2.0, 2.0, 2.0)]
    for t, low, high in cases:
        expected = np.minimum(np.maximum(t, low), high)
        got = _clip(t, low, high)
        assert (np.isnan(expected) and np.isnan(got)) or (
            got == expected and np.signbit(got) == np.signbit(expected)
        ), (t, low, high)


def test_lapack_kernels_equal_the_public_solve_and_inverse_bit_for_bit():
    from robots.impedance import _LAMBDA_REGULARISATION, _solve_and_invert

    rng = np.random.default_rng(4)
    a = rng.normal(size=(7, 7))
    m = a @ a.T + 7.0 * np.eye(7)  # a mass matrix: symmetric positive definite, kg m^2
    jac = rng.normal(size=(6, 7))
    m_inv_jt, lam = _solve_and_invert(m, jac)
    assert np.array_equal(m_inv_jt, np.linalg.solve(m, jac.T))
    assert np.array_equal(lam, np.linalg.inv(jac @ m_inv_jt + _LAMBDA_REGULARISATION))
    with pytest.raises(np.linalg.LinAlgError):
        _solve_and_invert(np.zeros((7, 7)), jac)
