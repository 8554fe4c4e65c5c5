"""Properties of the unit-quaternion and pose helpers (xyzw, Hamilton, log = theta/2 * axis)."""

import numpy as np
import pytest

from skills.quaternion import (
    QUAT_IDENTITY,
    check_quaternion,
    pose_compose,
    pose_in_frame,
    pose_inverse,
    quat_conjugate,
    quat_error,
    quat_exp,
    quat_from_matrix,
    quat_from_rotvec,
    quat_log,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
    quat_to_rotvec,
)


@pytest.fixture
def rng():
    return np.random.default_rng(4)


def random_quats(rng, n):
    return quat_normalize(rng.normal(size=(n, 4)))


def test_rotation_about_z_matches_convention():
    q = quat_from_rotvec([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(q, [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)], atol=1e-12)
    np.testing.assert_allclose(quat_rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)
    # log is half the rotation vector
    np.testing.assert_allclose(quat_log(q), [0.0, 0.0, np.pi / 4], atol=1e-12)


def test_multiply_matches_matrix_product(rng):
    a, b = random_quats(rng, 50), random_quats(rng, 50)
    np.testing.assert_allclose(
        quat_to_matrix(quat_multiply(a, b)), quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-12
    )
    np.testing.assert_allclose(
        quat_multiply(a, quat_conjugate(a)), np.tile(QUAT_IDENTITY, (50, 1)), atol=1e-12
    )


def test_rotate_matches_matrix(rng):
    q, v = random_quats(rng, 50), rng.normal(size=(50, 3))
    np.testing.assert_allclose(
        quat_rotate(q, v), np.einsum("nij,nj->ni", quat_to_matrix(q), v), atol=1e-12
    )


def test_matrix_round_trip_and_unit(rng):
    q = random_quats(rng, 200)
    back = quat_from_matrix(quat_to_matrix(q))
    # same rotation up to the double cover
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(back, axis=1), 1.0, atol=1e-12)
    assert np.all(back[:, 3] >= 0.0)


def test_exp_log_round_trip_and_small_angles(rng):
    v = rng.normal(size=(100, 3))
    v *= (rng.uniform(0.0, np.pi / 2 - 1e-3, size=100) / np.linalg.norm(v, axis=1))[:, None]
    np.testing.assert_allclose(quat_log(quat_exp(v)), v, atol=1e-12)
    tiny = np.array([1e-12, -2e-12, 3e-13])
    np.testing.assert_allclose(quat_log(quat_exp(tiny)), tiny, rtol=1e-9, atol=1e-20)
    np.testing.assert_allclose(quat_log(QUAT_IDENTITY), np.zeros(3), atol=0.0)


def test_log_takes_the_shorter_way(rng):
    q = random_quats(rng, 100)
    r_pos, r_neg = quat_to_rotvec(q), quat_to_rotvec(-q)
    np.testing.assert_allclose(r_pos, r_neg, atol=1e-12)
    assert np.all(np.linalg.norm(r_pos, axis=1) <= np.pi + 1e-12)
    # a rotation by 3/2 pi about z is reported as -pi/2 about z
    r = quat_to_rotvec(quat_from_rotvec([0.0, 0.0, 1.5 * np.pi]))
    np.testing.assert_allclose(r, [0.0, 0.0, -0.5 * np.pi], atol=1e-12)


def test_quat_error_turns_q_into_goal(rng):
    q, g = random_quats(rng, 50), random_quats(rng, 50)
    e = quat_error(g, q)
    turned = quat_multiply(quat_from_rotvec(e), q)
    np.testing.assert_allclose(np.abs(np.sum(turned * g, axis=1)), 1.0, atol=1e-12)


def test_pose_helpers(rng):
    p_a, q_a = rng.normal(size=3), random_quats(rng, 1)[0]
    p_b, q_b = rng.normal(size=3), random_quats(rng, 1)[0]
    p_rel, q_rel = pose_in_frame(p_a, q_a, p_b, q_b)
    p_back, q_back = pose_compose(p_b, q_b, p_rel, q_rel)
    np.testing.assert_allclose(p_back, p_a, atol=1e-12)
    np.testing.assert_allclose(q_back, q_a, atol=1e-12)
    p_i, q_i = pose_inverse(p_a, q_a)
    p_id, q_id = pose_compose(p_a, q_a, p_i, q_i)
    np.testing.assert_allclose(p_id, np.zeros(3), atol=1e-12)
    np.testing.assert_allclose(np.abs(q_id[3]), 1.0, atol=1e-12)
    # batched positions in one frame
    pts = rng.normal(size=(10, 3))
    p_rel_batch, _ = pose_in_frame(pts, np.tile(q_a, (10, 1)), p_b, q_b)
    np.testing.assert_allclose(p_rel_batch, (quat_to_matrix(q_b).T @ (pts - p_b).T).T, atol=1e-12)


@pytest.mark.parametrize(
    ("q", "match"),
    [
        ([0.0, 0.0, 1.0], "shape"),
        ([0.0, 0.0, 0.0, 2.0], "unit quaternion"),
        ([0.0, np.nan, 0.0, 1.0], "NaN"),
    ],
)
def test_check_quaternion_rejects_bad_input(q, match):
    with pytest.raises(ValueError, match=match):
        check_quaternion(q)


def test_normalize_rejects_zero():
    with pytest.raises(ValueError, match="zero"):
        quat_normalize(np.zeros(4))


def test_single_quaternion_fast_paths_match_the_batch_path_bit_for_bit(rng):
    # Single (4,)/(3,) inputs take a Python-float path; a batch of one takes the numpy one.
    # Episode logs are compared bit for bit, so the two must agree exactly, not to a tolerance.
    for _ in range(2000):
        a = quat_normalize(rng.normal(size=4))
        b = quat_normalize(a + rng.normal(size=4) * rng.choice([1e-9, 1e-4, 1.0]))
        v = rng.normal(size=3) * rng.choice([1e-10, 1e-5, 1e-2, 1.0])
        assert np.array_equal(quat_multiply(a, b), quat_multiply(a[None], b[None])[0])
        assert np.array_equal(quat_conjugate(b), quat_conjugate(b[None])[0])
        assert np.array_equal(quat_log(b), quat_log(b[None])[0])
        assert np.array_equal(quat_exp(v), quat_exp(v[None])[0])
        assert np.array_equal(quat_error(a, b), quat_error(a[None], b[None])[0])
