"""Jerk-limited halt and move-to: limits measured by finite differences of the stepped output."""

import numpy as np
import pytest

from skills.motion import Halt, MotionLimits, MotionState, MotionTarget, MoveTo
from skills.quaternion import quat_error, quat_from_rotvec, quat_multiply, quat_to_rotvec

DT = 1e-3  # s
LIMITS = MotionLimits(
    max_linear_velocity=0.5,
    max_linear_acceleration=3.0,
    max_linear_jerk=30.0,
    max_angular_velocity=1.5,
    max_angular_acceleration=6.0,
    max_angular_jerk=60.0,
)
P0 = np.array([0.45, -0.05, 0.30])
Q0 = quat_multiply(quat_from_rotvec([0.0, 0.4, 0.0]), quat_from_rotvec([np.pi, 0.0, 0.0]))
TOL = 1e-6  # relative numerical tolerance on measured peaks


def run(motion, extra_steps=20, max_steps=20000):
    """Step until finished (plus a few hold steps); stack outputs with the start state first."""
    p, q = motion.pose()
    v, w = motion.twist()
    rows = [(p, q, v, w, False)]
    n_finish = None
    for k in range(max_steps):
        rows.append(motion.step())
        if rows[-1][4] and n_finish is None:
            n_finish = k + 1
        if n_finish is not None and k + 1 >= n_finish + extra_steps:
            break
    assert n_finish is not None, "motion did not finish"
    p, q, v, w, done = (np.array(c) for c in zip(*rows, strict=True))
    return p, q, v, w, done, n_finish


def peaks(x, dt=DT):
    """Per-axis peak |velocity|, |acceleration|, |jerk| from finite differences of samples."""
    v = np.diff(x, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    j = np.diff(a, axis=0) / dt
    return np.abs(v).max(), np.abs(a).max(), np.abs(j).max()


def rotvec_rel(q, q0):
    return quat_to_rotvec(quat_multiply(q, np.array([-1, -1, -1, 1.0]) * q0))


def assert_within_limits(p, q, q0, v_start=(0.0, 0.0)):
    _, a_lin, j_lin = peaks(p)
    _, a_rot, j_rot = peaks(rotvec_rel(q, q0))
    assert a_lin <= LIMITS.max_linear_acceleration * (1 + TOL)
    assert j_lin <= LIMITS.max_linear_jerk * (1 + TOL)
    assert a_rot <= LIMITS.max_angular_acceleration * (1 + TOL)
    assert j_rot <= LIMITS.max_angular_jerk * (1 + TOL)
    return a_lin, j_lin, a_rot, j_rot


def test_halt_from_0p3_mps_reaches_rest_within_limits():
    # along x: per-axis limits make the 0.3 m/s axis the one that sets the duration
    v0 = np.array([0.3, 0.0, 0.0])
    w0 = np.array([0.0, 0.0, 0.5])
    halt = Halt(MotionState(P0, Q0, v0, w0), limits=LIMITS, dt=DT)
    p, q, v, w, done, n = run(halt)
    a_lin, j_lin, _, _ = assert_within_limits(p, q, Q0)
    # the stop really is jerk-limited at the limit: triangular acceleration 3 m/s^2, 0.2 s
    assert j_lin == pytest.approx(LIMITS.max_linear_jerk, rel=1e-3)
    assert halt.duration == pytest.approx(0.2, abs=2 * DT)
    assert n * DT == pytest.approx(halt.duration, abs=DT)
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-12)
    np.testing.assert_allclose(w[-1], 0.0, atol=1e-12)
    # at rest and holding: the last samples do not move
    np.testing.assert_allclose(np.diff(p[-20:], axis=0), 0.0, atol=1e-15)
    assert np.all(done[n:])
    # a straight-line stop (phase synchronised), 30 mm for 0.3 m/s at these limits
    travel = p[-1] - P0
    assert np.linalg.norm(np.cross(travel, v0)) <= 1e-9
    assert np.linalg.norm(travel) == pytest.approx(0.3 * 0.2 / 2, rel=1e-2)


def test_halt_from_nonzero_acceleration():
    v0, a0 = np.array([0.3, 0.0, -0.1]), np.array([1.5, 0.5, 0.0])
    w0, alpha0 = np.array([0.2, -0.3, 0.0]), np.array([0.0, 1.0, 0.0])
    halt = Halt(MotionState(P0, Q0, v0, w0, a0, alpha0), limits=LIMITS, dt=DT)
    p, q, v, w, _, _ = run(halt)
    assert_within_limits(p, q, Q0)
    # continuous with the start state: the first sample follows v0 + a0 dt
    np.testing.assert_allclose(v[1], v0 + a0 * DT, atol=LIMITS.max_linear_jerk * DT**2)
    np.testing.assert_allclose(w[1], w0 + alpha0 * DT, atol=LIMITS.max_angular_jerk * DT**2)
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-12)
    np.testing.assert_allclose(w[-1], 0.0, atol=1e-12)


def test_move_to_arrives_at_rest_within_limits():
    target_p = P0 + np.array([-0.10, 0.15, 0.12])
    target_q = quat_multiply(quat_from_rotvec([0.3, -0.9, 0.2]), Q0)
    move = MoveTo(MotionState(P0, Q0), MotionTarget(target_p, target_q), limits=LIMITS, dt=DT)
    p, q, v, w, _, n = run(move)
    assert n * DT == pytest.approx(move.duration, abs=DT)
    assert np.linalg.norm(p[-1] - target_p) <= 1e-4
    assert np.linalg.norm(quat_error(target_q, q[-1])) <= 1e-4
    np.testing.assert_allclose(np.concatenate([v[-1], w[-1]]), 0.0, atol=1e-12)
    v_lin = peaks(p)[0]
    v_rot = peaks(rotvec_rel(q, Q0))[0]
    assert v_lin <= LIMITS.max_linear_velocity * (1 + TOL)
    assert v_rot <= LIMITS.max_angular_velocity * (1 + TOL)
    assert_within_limits(p, q, Q0)


def test_move_to_from_moving_state_and_angular_velocity_is_consistent():
    target_p = P0 + np.array([0.0, 0.0, 0.10])
    target_q = quat_multiply(quat_from_rotvec([0.0, -0.4, 0.0]), Q0)  # back upright
    v0, a0 = np.array([0.25, 0.0, -0.2]), np.array([0.0, 2.0, -1.0])  # moving away
    w0, alpha0 = np.array([0.0, 0.8, 0.3]), np.array([2.0, 0.0, 0.0])
    start = MotionState(P0, Q0, v0, w0, a0, alpha0)
    move = MoveTo(start, MotionTarget(target_p, target_q), limits=LIMITS, dt=DT)
    p, q, v, w, _, _ = run(move)
    assert np.linalg.norm(p[-1] - target_p) <= 1e-4
    assert np.linalg.norm(quat_error(target_q, q[-1])) <= 1e-4
    assert_within_limits(p, q, Q0)
    # reported base-frame angular velocity matches the orientation's finite differences
    w_fd = quat_error(q[1:], q[:-1]) / DT
    np.testing.assert_allclose(w_fd, 0.5 * (w[1:] + w[:-1]), atol=1e-3)
    v_fd = np.diff(p, axis=0) / DT
    np.testing.assert_allclose(v_fd, 0.5 * (v[1:] + v[:-1]), atol=1e-4)


def test_move_to_arrives_at_a_target_twist():
    # A resumed skill rejoins its course in motion: the move ends on the target pose at the
    # target twist, the angular part mapped through the left Jacobian exactly.
    target_p = P0 + np.array([0.05, -0.10, -0.12])
    target_q = quat_multiply(quat_from_rotvec([0.0, 0.6, 0.0]), Q0)
    v_t, w_t = np.array([0.02, 0.0, -0.15]), np.array([0.0, 0.4, 0.1])  # m/s, rad/s
    move = MoveTo(
        MotionState(P0, Q0), MotionTarget(target_p, target_q, v_t, w_t), limits=LIMITS, dt=DT
    )
    p, q, v, w, done, n = run(move, extra_steps=0)
    assert np.linalg.norm(p[-1] - target_p) <= 1e-4
    assert np.linalg.norm(quat_error(target_q, q[-1])) <= 1e-4
    np.testing.assert_allclose(v[-1], v_t, atol=1e-6)
    np.testing.assert_allclose(w[-1], w_t, atol=1e-6)
    assert_within_limits(p, q, Q0)


def test_move_to_refuses_a_target_twist_beyond_the_limits():
    with pytest.raises(ValueError, match="target twist .* exceeds the velocity limits"):
        MoveTo(MotionState(P0, Q0), MotionTarget(P0 + 0.1, Q0, [0.0, 0.0, -0.6]), limits=LIMITS)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_linear_jerk": -1.0}, "max_linear_jerk must be a finite number > 0"),
        ({"max_angular_velocity": 0.0}, "max_angular_velocity"),
        ({"max_linear_acceleration": float("nan")}, "max_linear_acceleration"),
        ({"max_angular_jerk": "fast"}, "max_angular_jerk"),
    ],
)
def test_limits_are_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MotionLimits(**kwargs)


def test_bad_state_raises():
    with pytest.raises(ValueError, match=r"position must have shape \(3,\)"):
        Halt(MotionState(np.zeros(2), Q0))
    with pytest.raises(ValueError, match="unit quaternion"):
        Halt(MotionState(P0, 2 * Q0))
    with pytest.raises(ValueError, match="linear_velocity contains NaN"):
        Halt(MotionState(P0, Q0, np.array([np.nan, 0.0, 0.0])))
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        Halt(MotionState(P0, Q0), dt=0.0)
    with pytest.raises(ValueError, match="target_quaternion must be a unit quaternion"):
        MoveTo(MotionState(P0, Q0), MotionTarget(P0, np.array([0.0, 0.0, 0.0, 0.5])))
    with pytest.raises(ValueError, match="limits must be a MotionLimits"):
        MoveTo(MotionState(P0, Q0), MotionTarget(P0, Q0), limits={"max_linear_velocity": 1.0})


def test_a_move_to_where_the_arm_already_rests_finishes_at_once():
    # Met in a recover run (perturbation, test episode 409): a retreat pose reached to the
    # last bit, a rotational rate of 2e-16 rad/s left over, and a target 7e-17 rad away made
    # ruckig 0.19 fail ("error in step 2"). Rounding is not motion: the arm holds its pose.
    p = np.array([0.3514549756003491, -0.1167099254642823, 0.33])
    target = p + np.array([1e-16, 0.0, 0.0])  # a rounding error away
    q_target = quat_from_rotvec([-7.3e-17, 0.0, -7.3e-17])
    motion = MoveTo(
        MotionState(
            p,
            np.array([0.0, 0.0, 0.0, 1.0]),
            linear_velocity=[-8.7e-19, 6.9e-18, -1.4e-17],
            angular_velocity=[2.2e-16, 3.1e-23, 3.1e-23],
        ),
        MotionTarget(target, q_target),
        limits=MotionLimits(0.5, 3.0, 30.0, 1.5, 15.0, 300.0),
        dt=2e-3,
    )
    pos, _, v, _, done = motion.step()
    assert done and motion.duration == 0.0
    assert np.linalg.norm(pos - p) < 1e-9 and np.linalg.norm(v) == 0.0  # held, within 1 nm
