"""Physical properties of the Cartesian DMP: reproduction, convergence, goal shift, stopping."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from skills.dmp import FORMAT_VERSION, CartesianDMP, Demonstration, DMPHyperparameters
from skills.quaternion import (
    pose_compose,
    pose_in_frame,
    quat_error,
    quat_from_rotvec,
    quat_multiply,
    quat_rotate,
)

DT = 0.005  # s, control period of the rollouts (internally 1 ms substeps)
Q_DOWN = quat_from_rotvec([np.pi, 0.0, 0.0])  # gripper pointing down


def make_demo(duration=2.0, dt=0.01, offset=None, tilt=1.2):
    """A pour-like motion: min-jerk transport with a lift, and a tilt with a wobble."""
    offset = np.zeros(3) if offset is None else offset
    t = np.arange(0.0, duration + dt / 2, dt)
    u = t / duration
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    p0 = np.array([0.45, -0.10, 0.30])
    p1 = np.array([0.55, 0.15, 0.22]) + offset
    p = p0 + np.outer(mj, p1 - p0)
    p[:, 2] += 0.06 * np.sin(np.pi * mj)
    r = np.outer(mj, [0.0, tilt, 0.3]) + np.outer(np.sin(np.pi * mj) ** 2, [0.15, 0.0, 0.0])
    q = quat_multiply(quat_from_rotvec(r), Q_DOWN)
    return Demonstration(t + 3.0, p, q)  # arbitrary time origin


@pytest.fixture(scope="module")
def demo():
    return make_demo()


@pytest.fixture(scope="module")
def dmp(demo):
    return CartesianDMP().fit(demo)


def rollout_from(dmp, demo, duration, tracking_error=0.0, **reset_kwargs):
    dmp.reset((demo.positions[0], demo.quaternions[0]), **reset_kwargs)
    return dmp.rollout(DT, duration, tracking_error=tracking_error)


def test_reproduces_demonstration(dmp, demo):
    out = rollout_from(dmp, demo, demo.duration)
    t_demo = demo.times - demo.times[0]
    p_ref = np.column_stack([np.interp(out["t"], t_demo, demo.positions[:, i]) for i in range(3)])
    idx = np.rint(out["t"] / 0.01).astype(int)
    on_grid = np.isclose(out["t"] / 0.01, idx)
    rms_p = np.sqrt(np.mean(np.sum((out["position"] - p_ref) ** 2, axis=1)))
    e_o = quat_error(demo.quaternions[idx[on_grid]], out["quaternion"][on_grid])
    rms_o = np.sqrt(np.mean(np.sum(e_o**2, axis=1)))
    assert rms_p <= 2e-3
    assert rms_o <= 0.02
    assert out["progress"][-1] == pytest.approx(1.0)


def test_converges_to_goal_and_is_done(dmp, demo):
    dmp.reset((demo.positions[0], demo.quaternions[0]))
    assert not dmp.done
    for _ in range(int(3 * demo.duration / DT)):
        p, q, v, w, _ = dmp.step(DT)
        if dmp.done:
            break
    assert dmp.done
    assert np.linalg.norm(p - demo.positions[-1]) <= 1e-3
    assert np.linalg.norm(quat_error(demo.quaternions[-1], q)) <= 1e-2
    dmp.rollout(DT, 2 * demo.duration)  # keep converging
    p, q, v, w, _ = dmp.step(DT)
    assert np.linalg.norm(p - demo.positions[-1]) <= 1e-5
    assert np.linalg.norm(v) <= 1e-4 and np.linalg.norm(w) <= 1e-3


def test_shifted_goal_shifts_endpoint_exactly(dmp, demo):
    shift = np.array([0.05, -0.03, 0.02])
    goal = demo.positions[-1] + shift, demo.quaternions[-1]
    base = rollout_from(dmp, demo, 3 * demo.duration)
    moved = rollout_from(dmp, demo, 3 * demo.duration, goal_pose=goal)
    np.testing.assert_allclose(moved["position"][-1] - base["position"][-1], shift, atol=1e-6)
    # linear in the goal: the difference is the critically damped step response
    omega = np.sqrt(dmp.alpha_z * dmp.beta_z) / demo.duration
    t = moved["t"][:, None]
    expected = shift * (1.0 - (1.0 + omega * t) * np.exp(-omega * t))
    np.testing.assert_allclose(moved["position"] - base["position"], expected, atol=2e-4)


def test_quaternions_stay_unit(dmp, demo):
    out = rollout_from(dmp, demo, 2 * demo.duration, tau=0.7 * demo.duration)
    np.testing.assert_allclose(np.linalg.norm(out["quaternion"], axis=1), 1.0, atol=1e-9)


def test_temporal_scaling(dmp, demo):
    slow = rollout_from(dmp, demo, 2 * demo.duration, tau=2 * demo.duration)
    fast = rollout_from(dmp, demo, demo.duration)
    # the slow run at time 2t is where the fast run was at t
    np.testing.assert_allclose(slow["position"][1::2], fast["position"], atol=5e-4)
    np.testing.assert_allclose(
        slow["linear_velocity"][1::2], fast["linear_velocity"] / 2, atol=2e-3
    )


def test_progress_definition_and_monotone(dmp, demo):
    out = rollout_from(dmp, demo, 1.5 * demo.duration)
    assert np.all(np.diff(out["progress"]) >= 0.0)
    k = int(round(0.5 * demo.duration / DT)) - 1
    assert out["progress"][k] == pytest.approx(0.5, abs=1e-9)
    assert out["s"][k] == pytest.approx(np.exp(-0.5 * dmp.alpha_s), rel=1e-9)


def test_phase_stopping_slows_progress_while_held(dmp, demo):
    nominal = rollout_from(dmp, demo, 1.0)
    held = rollout_from(dmp, demo, 1.0, tracking_error=0.05)  # 5 cm held for 1 s
    assert nominal["progress"][-1] == pytest.approx(1.0 / demo.duration, abs=1e-9)
    assert held["progress"][-1] < 0.25 * nominal["progress"][-1]
    assert held["progress"][-1] == pytest.approx(
        nominal["progress"][-1] / (1 + dmp.alpha_err * 0.05), rel=1e-6
    )
    # a (6,) error [position (m), orientation (rad)] works the same way
    dmp.reset((demo.positions[0], demo.quaternions[0]))
    dmp.step(1.0, tracking_error=np.array([0.03, 0.04, 0.0, 0.0, 0.0, 0.0]))
    assert dmp.progress == pytest.approx(held["progress"][-1], rel=1e-6)
    # released, the skill still finishes
    dmp.rollout(DT, 3 * demo.duration)
    assert dmp.done


def test_object_frame_execution_follows_moved_object(demo):
    obj_a = np.array([0.6, 0.1, 0.05]), quat_from_rotvec([0.0, 0.0, 0.3])
    obj_b = np.array([0.4, -0.2, 0.10]), quat_from_rotvec([0.0, 0.1, -0.9])
    dmp = CartesianDMP().fit([demo], object_poses=[obj_a])
    # the learned goal is relative to the object
    p_goal_rel, _ = pose_in_frame(demo.positions[-1], demo.quaternions[-1], *obj_a)
    np.testing.assert_allclose(dmp.goal_position_, p_goal_rel, atol=1e-12)

    def start_for(obj):  # the demo start, rigidly attached to the object
        return pose_compose(*obj, *pose_in_frame(demo.positions[0], demo.quaternions[0], *obj_a))

    dmp.reset(start_for(obj_a), object_pose=obj_a)
    run_a = dmp.rollout(DT, 1.5 * demo.duration)
    dmp.reset(start_for(obj_b), object_pose=obj_b)
    run_b = dmp.rollout(DT, 1.5 * demo.duration)
    rel_a = pose_in_frame(run_a["position"], run_a["quaternion"], *obj_a)
    rel_b = pose_in_frame(run_b["position"], run_b["quaternion"], *obj_b)
    np.testing.assert_allclose(rel_b[0], rel_a[0], atol=1e-9)
    np.testing.assert_allclose(np.abs(np.sum(rel_a[1] * rel_b[1], axis=1)), 1.0, atol=1e-9)
    # base-frame velocities are rotated with the object
    q_ba = quat_multiply(obj_b[1], np.array([-1, -1, -1, 1]) * obj_a[1])
    np.testing.assert_allclose(
        run_b["linear_velocity"], quat_rotate(q_ba, run_a["linear_velocity"]), atol=1e-9
    )
    # and the run ends at the goal attached to the moved object
    p_goal_b, _ = pose_compose(*obj_b, dmp.goal_position_, dmp.goal_quaternion_)
    assert np.linalg.norm(run_b["position"][-1] - p_goal_b) <= 1e-3
    # from the demo's own start with object A, it reproduces the base-frame demo
    assert np.linalg.norm(run_a["position"][-1] - demo.positions[-1]) <= 1e-3


def test_multiple_demonstrations_with_timing_variation():
    rng = np.random.default_rng(7)
    durations = 2.0 * (1 + rng.uniform(-0.15, 0.15, size=3))
    demos = [make_demo(duration=d, offset=rng.normal(0.0, 0.002, size=3)) for d in durations]
    dmp = CartesianDMP().fit(demos)
    assert dmp.n_demonstrations_ == 3
    assert dmp.tau_ == pytest.approx(np.mean([d.duration for d in demos]))
    for d in demos:
        goal = d.positions[-1], d.quaternions[-1]
        out = rollout_from(dmp, d, d.duration, tau=d.duration, goal_pose=goal)
        t_demo = d.times - d.times[0]
        p_ref = np.column_stack([np.interp(out["t"], t_demo, d.positions[:, i]) for i in range(3)])
        assert np.sqrt(np.mean(np.sum((out["position"] - p_ref) ** 2, axis=1))) <= 2e-3


def test_reset_restores_and_serialisation_round_trips(dmp, demo, tmp_path):
    first = rollout_from(dmp, demo, 0.5)
    again = rollout_from(dmp, demo, 0.5)
    np.testing.assert_array_equal(first["position"], again["position"])

    from_json = CartesianDMP.from_dict(json.loads(json.dumps(dmp.to_dict(json_compatible=True))))
    np.savez(tmp_path / "dmp.npz", **dmp.to_dict())
    with np.load(tmp_path / "dmp.npz") as data:
        from_npz = CartesianDMP.from_dict(dict(data))
    for loaded in (from_json, from_npz):
        np.testing.assert_array_equal(loaded.weights_, dmp.weights_)
        out = rollout_from(loaded, demo, 0.5)
        np.testing.assert_array_equal(out["position"], first["position"])

    bad = dmp.to_dict()
    bad["format_version"] = FORMAT_VERSION + 1
    with pytest.raises(ValueError, match="format_version"):
        CartesianDMP.from_dict(bad)
    bad = dmp.to_dict()
    bad["weights_"] = bad["weights_"][:, :3]
    with pytest.raises(ValueError, match="weights_"):
        CartesianDMP.from_dict(bad)


def test_bad_demonstrations_raise(demo):
    t, p, q = demo.times, demo.positions, demo.quaternions
    with pytest.raises(ValueError, match="positions must have shape"):
        Demonstration(t, p[:, :2], q)
    with pytest.raises(ValueError, match="quaternions must have shape"):
        Demonstration(t, p, q[:-1])
    with pytest.raises(ValueError, match="unit quaternion"):
        Demonstration(t, p, 2.0 * q)
    p_nan = p.copy()
    p_nan[10, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        Demonstration(t, p_nan, q)
    with pytest.raises(ValueError, match="strictly increasing"):
        Demonstration(t[::-1], p, q)
    with pytest.raises(ValueError, match="object_poses has 2 entries"):
        CartesianDMP().fit([demo], object_poses=[(np.zeros(3), q[0])] * 2)
    with pytest.raises(ValueError, match="n_basis"):
        CartesianDMP(n_basis=1)


def test_bad_runtime_input_raises(dmp, demo):
    start = demo.positions[0], demo.quaternions[0]
    with pytest.raises(RuntimeError, match="not fitted"):
        CartesianDMP().reset(start)
    with pytest.raises(RuntimeError, match="reset"):
        CartesianDMP().fit(demo).step(DT)
    with pytest.raises(ValueError, match="tau must be finite and > 0"):
        dmp.reset(start, tau=-1.0)
    with pytest.raises(ValueError, match="start_pose quaternion must be a unit quaternion"):
        dmp.reset((demo.positions[0], np.array([0.0, 0.0, 0.5, 0.5])))
    with pytest.raises(ValueError, match=r"goal_pose position must have shape \(3,\)"):
        dmp.reset(start, goal_pose=(np.zeros(2), demo.quaternions[-1]))
    with pytest.raises(ValueError, match="object_pose quaternion contains NaN"):
        dmp.reset(start, object_pose=(np.zeros(3), np.array([np.nan, 0, 0, 1.0])))
    dmp.reset(start)
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        dmp.step(0.0)
    with pytest.raises(ValueError, match="tracking_error must be >= 0"):
        dmp.step(DT, tracking_error=-0.01)
    with pytest.raises(ValueError, match="tracking_error contains NaN"):
        dmp.step(DT, tracking_error=np.nan)
    with pytest.raises(ValueError, match=r"tracking_error must be a scalar"):
        dmp.step(DT, tracking_error=np.zeros(3))


def test_long_skill_ending_in_a_fast_move_settles_on_its_goal():
    """A slow skill (tau 18 s) whose demonstration still moves at its end stays at its goal
    once its phase is over, and is done soon after tau."""
    from skills.keyframes import ReferenceMotion

    start = (np.array([0.4, 0.0, 0.2]), np.array([0.0, 0.0, 0.0, 1.0]))
    keys = [
        (16.5, np.array([0.4, 0.05, 0.2]), start[1]),
        (18.0, np.array([0.4, 0.05, 0.35]), start[1]),
    ]  # 15 cm in the last 1.5 s
    motion = ReferenceMotion.from_keyframes(start, keys, (np.zeros(3), start[1]))
    times = np.arange(0.0, motion.duration + 1e-9, 0.01)
    pos, quat, _ = motion.sample_many(times)
    dmp = CartesianDMP(max_substep=0.005).fit([Demonstration(times, pos, quat)])
    dmp.reset(start_pose=start)
    goal = pos[-1]
    worst_after_tau, t = 0.0, 0.0
    while not dmp.done and t < 40.0:
        p, *_ = dmp.step(0.01)
        t += 0.01
        if dmp.progress >= 1.0:
            worst_after_tau = max(worst_after_tau, float(np.linalg.norm(p - goal)))
    assert dmp.done and t < motion.duration + 3.0
    assert worst_after_tau < 5e-3


def test_resuming_at_a_phase_rejoins_the_demonstration(dmp, demo):
    # Reset on the demonstration's pose at 40 % of its duration, at progress 0.4 and at rest
    # (as after a settle): the rest of the motion rejoins the demonstration's rest, off it by
    # the transient of starting from zero velocity, and ends on its goal.
    i = int(round(0.4 * (len(demo.times) - 1)))
    dmp.reset((demo.positions[i], demo.quaternions[i]), progress=0.4)
    assert dmp.progress == pytest.approx(0.4)
    assert dmp.time == pytest.approx(0.4 * dmp.tau)
    rest = demo.duration - (demo.times[i] - demo.times[0])
    out = dmp.rollout(DT, rest)
    t_demo = demo.times[i:] - demo.times[i]
    p_ref = np.column_stack(
        [np.interp(out["t"] - out["t"][0] + DT, t_demo, demo.positions[i:, k]) for k in range(3)]
    )
    error = np.linalg.norm(out["position"] - p_ref, axis=1)
    assert np.sqrt(np.mean(error**2)) <= 0.01 and error[-1] <= 2e-3  # m
    assert out["progress"][-1] == pytest.approx(1.0)
    for outside in (-0.1, 1.01):
        with pytest.raises(ValueError, match=r"progress must lie in \[0, 1\]"):
            dmp.reset((demo.positions[0], demo.quaternions[0]), progress=outside)


def test_a_reset_at_progress_1_is_the_end_of_the_phase_and_converges_to_the_goal(dmp, demo):
    # A skill interrupted after its phase had ended (the arm converging to its goal) resumes at
    # progress 1: the phase at its end s_end, the clock at tau, no forcing term left. From 3 cm
    # off the goal, moving at 6 cm/s and 0.2 rad/s, the attractor alone (the same DMP with no
    # weights) pulls the state to the goal: a critically damped spring, done within 1.5 s.
    goal_p, goal_q = dmp.goal_position_, dmp.goal_quaternion_
    start = (
        goal_p + np.array((0.02, -0.015, 0.015)),
        quat_multiply(quat_from_rotvec((0.0, 0.1, 0.0)), goal_q),
    )
    twist = np.array((0.05, 0.0, -0.03, 0.0, 0.2, 0.0))  # m/s, rad/s
    dmp.reset(start, start_twist=twist, progress=1.0)
    assert dmp.s == dmp.s_end and dmp.progress == 1.0 and dmp.time == pytest.approx(dmp.tau)
    assert not dmp.done
    out = dmp.rollout(DT, 1.5)
    unforced = replace(dmp.parameters_, weights=np.zeros_like(dmp.weights_))
    spring = CartesianDMP.from_parameters(dmp.hyperparameters, unforced)
    spring.reset(start, start_twist=twist)
    alone = spring.rollout(DT, 1.5)
    np.testing.assert_allclose(out["position"], alone["position"], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(out["quaternion"], alone["quaternion"], rtol=0.0, atol=1e-12)
    assert np.all(out["progress"] == 1.0)
    assert dmp.done
    assert np.linalg.norm(out["position"][-1] - goal_p) <= dmp.goal_tolerance  # m
    assert np.linalg.norm(quat_error(goal_q, out["quaternion"][-1])) <= dmp.rotation_tolerance


def test_hyperparameters_come_as_a_dataclass_or_as_its_fields(demo):
    hyper = DMPHyperparameters(n_basis=12, alpha_err=30.0)
    a = CartesianDMP(hyper).fit(demo)
    b = CartesianDMP(n_basis=12, alpha_err=30.0).fit(demo)
    np.testing.assert_array_equal(a.weights_, b.weights_)
    assert a.n_basis == 12 and a.beta_z == a.alpha_z / 4.0  # critical damping by default
    with pytest.raises(TypeError, match="not both"):
        CartesianDMP(hyper, n_basis=10)
    assert not hasattr(CartesianDMP(), "weights_")  # unfitted: no fitted attributes
    again = CartesianDMP.from_parameters(a.hyperparameters, a.parameters_)
    start = demo.positions[0], demo.quaternions[0]
    for dmp in (a, again):
        dmp.reset(start)
    np.testing.assert_array_equal(
        a.rollout(DT, 0.3)["position"], again.rollout(DT, 0.3)["position"]
    )


@pytest.mark.parametrize("task", ["pouring", "box_grasping"])
def test_the_shipped_dmps_load_and_save_in_their_format(task):
    path = Path(__file__).resolve().parents[1] / "models" / task / "dmps.json"
    if not path.exists():
        pytest.skip(f"no {path}")
    for data in json.loads(path.read_text())["skills"].values():
        saved = CartesianDMP.from_dict(data).to_dict(json_compatible=True)
        assert list(saved) == list(data)  # the same keys in the same order
        for key, value in data.items():
            if isinstance(value, str):
                assert saved[key] == value
            else:  # quaternions are normalised on loading: the last bit may change
                np.testing.assert_allclose(saved[key], value, rtol=0.0, atol=1e-15)
