"""Box grasping in simulation: nominal success, the four anomalies, springs, determinism.

Episodes run the task YAML's scripted reference motion (``skills.demonstration.perform_reference``
without variability) in worker processes (2 at a time), once per (condition, seed), shared by the
tests of this module and of ``test_box_grasping_labels``. Each monitor tick logs a row (time,
skill, progress, ground truth, VLM label, wrench, TCP pose and the world's ``log_values``). The
default run uses 5 seeds; ``-m slow`` adds the 20-seed statistics.
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pybullet as pb
import pytest

SEEDS = list(range(5))
SLOW_SEEDS = list(range(20))
RANDOMISATION = {
    "object_position": 0.01,
    "friction": (0.5, 0.9),
    "colour_jitter": 0.1,
    "wrench_noise": 0.2,
}
# Skills each condition needs (the pushes end long before the lock).
SKILLS = {
    "nominal": None,
    "box_missed": None,
    "slides_locked": 3,
    "push_free_space": 2,
    "pull_tensioning": 3,
    "rotate_early": "rotate_early",
}


def episode(condition: str, seed: int) -> dict:
    """One episode's per-tick log and final state as plain arrays (runs in a worker process)."""
    from dataclasses import replace

    from demo.config.task import load_task
    from robots.box_grasping import BoxGraspingWorld
    from robots.config import RandomisationConfig
    from robots.registry import world_type
    from skills.demonstration import perform_reference

    task = load_task("box_grasping")
    anomaly = None
    anomalies = world_type("box_grasping").anomalies
    if condition in anomalies:
        anomaly = anomalies[condition]()
    randomisation = replace(RandomisationConfig(), **RANDOMISATION)
    rng = np.random.default_rng(seed)
    world = BoxGraspingWorld(task.world, rng, anomaly=anomaly, randomisation=randomisation)
    rows: list[dict] = []

    def record(skill: str, progress: float, _features: dict) -> None:
        world.on_tick(skill, progress)
        position, quaternion = world.robot.tcp_pose()
        rows.append(
            {
                "t": world.time,
                "skill": skill,
                "progress": progress,
                "ground_truth": world.ground_truth(),
                "label": world.vlm_label(skill, progress),
                "wrench": world.robot.wrench(),
                "tcp_position": position,
                "tcp_quaternion": quaternion,
                **world.log_values(),
            }
        )

    try:
        skills = list(task.skills)
        n = SKILLS[condition]
        if n == "rotate_early":
            skills = [skills[0], skills[3]]  # rotate straight after the approach
        elif n is not None:
            skills = skills[:n]
        perform_reference(
            world.robot,
            skills,
            rng,
            control_steps_per_tick=world.world.rates.control_steps_per_monitor,
            settle_time=0.2 if n is None else 0.0,
            on_tick=[record],
        )
        out = {k: np.asarray([row[k] for row in rows]) for k in rows[0]}
        out["success"] = world.success()
        out["held"] = world.held
        out["latched"] = world.latched
        out["peak_force"] = world.peak_force
        out["peak_impact_force"] = world.peak_impact_force
        out["damage_force"] = world.config.damage_force
        force = [np.asarray(d.force) for d in world.robot.disturbances]
        out["disturbance"] = force[0] if force else np.zeros(3)
        out["sim_time"] = world.time
        return out
    finally:
        world.close()


@functools.cache
def _pool() -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=min(2, os.cpu_count() or 1))


_cache: dict[tuple[str, int], dict] = {}


def runs(condition: str, seeds: list[int]) -> list[dict]:
    """Episodes for ``seeds``, computed in parallel once per (condition, seed)."""
    todo = [s for s in seeds if (condition, s) not in _cache]
    for s, result in zip(todo, _pool().map(episode, [condition] * len(todo), todo), strict=True):
        _cache[(condition, s)] = result
    return [_cache[(condition, s)] for s in seeds]


def _warm(conditions: list[str], seeds: list[int]) -> None:
    """Submit every missing episode at once, so both workers stay busy."""
    jobs = [(c, s) for c in conditions for s in seeds if (c, s) not in _cache]
    futures = [_pool().submit(episode, c, s) for c, s in jobs]
    for job, fut in zip(jobs, futures, strict=True):
        _cache[job] = fut.result()


@pytest.fixture(scope="module", autouse=True)
def _all_default_runs():
    _warm(list(SKILLS), SEEDS)
    yield
    _pool().shutdown()
    _pool.cache_clear()


# --- hit criteria (each returns True if the episode shows the effect and its ground truth) ----
def nominal_ok(r: dict) -> bool:
    return (
        bool(r["success"]) and r["peak_force"] < r["damage_force"] and not r["ground_truth"].any()
    )


def missed_ok(r: dict) -> bool:
    gt, skill = r["ground_truth"], r["skill"]
    return (
        not r["held"]
        and r["peak_force"] < 1.0  # N: the feet never touch the box
        and not gt[skill == "approach"].any()
        and gt[skill == "push_down"].any()
        and gt[skill == "rotate"].all()
    )


def locked_ok(r: dict, nominal_peak: float) -> bool:
    gt, contact = r["ground_truth"], r["contact_force"] > 0.5
    onset = int(np.argmax(gt)) if gt.any() else -1
    return (
        r["peak_force"] > nominal_peak
        and max(abs(r["slide_left"]).max(), abs(r["slide_right"]).max()) < 0.005
        and onset >= 0
        and not gt[:onset].any()
        and gt[onset:].all()
        and bool(contact[onset:].any())
    )


def push_ok(r: dict) -> bool:
    gt = r["ground_truth"]
    d = r["disturbance"]
    if not gt.any() or not np.any(d):
        return False
    magnitude = float(np.linalg.norm(d))
    sensed = r["wrench"][gt, :3] @ (d / magnitude)  # N along the push, wrist sensor
    return bool(sensed.max() > 0.5 * magnitude) and bool((r["applied_force"][gt] > 0).any())


# --- the tests -------------------------------------------------------------------------------
def test_nominal_box_ends_held_under_the_damage_limit():
    results = runs("nominal", SEEDS)
    assert [nominal_ok(r) for r in results] == [True] * len(SEEDS), [
        (r["success"], round(r["peak_force"], 1)) for r in results
    ]


@pytest.mark.parametrize(
    "condition", ["box_missed", "slides_locked", "push_free_space", "pull_tensioning"]
)
def test_injector_produces_its_anomaly_and_ground_truth_marks_it(condition):
    nominal_peak = max(r["peak_force"] for r in runs("nominal", SEEDS))
    check = {
        "box_missed": missed_ok,
        "slides_locked": lambda r: locked_ok(r, nominal_peak),
        "push_free_space": push_ok,
        "pull_tensioning": push_ok,
    }[condition]
    hits = sum(check(r) for r in runs(condition, SEEDS))
    assert hits >= len(SEEDS) - 1, f"{condition}: {hits}/{len(SEEDS)}"


def test_springs_compress_on_the_rim_and_the_wrist_reads_the_spring_force():
    for r in runs("nominal", SEEDS):
        end = np.flatnonzero(r["skill"] == "push_down")[-1]  # pressed, nearly at rest
        assert min(r["slide_left"][end], r["slide_right"][end]) > 0.015  # m compressed
        # Slide axis: -z of the gripper (the TCP link shares its orientation), base frame.
        rot = np.asarray(pb.getMatrixFromQuaternion(r["tcp_quaternion"][end])).reshape(3, 3)
        along_slides = float(r["wrench"][end, :3] @ -rot[:, 2])
        spring = r["spring_force"][end]
        # Quasi-static slide: contact force along its axis = spring force (the slides' weight is
        # compensated); tolerance: 1 N + 5 % (damping, sensor noise 0.2 N, motion).
        assert abs(along_slides - spring) < 1.0 + 0.05 * spring, (along_slides, spring)


def test_rotating_too_early_collides_and_does_not_lock():
    nominal_peak = max(r["peak_force"] for r in runs("nominal", SEEDS))
    for r in runs("rotate_early", SEEDS):
        assert not r["latched"]
        assert r["peak_impact_force"] > 2.0 * nominal_peak  # a collision spike on the rim


def test_same_seed_same_log_different_seed_different_log():
    first = runs("nominal", [0])[0]
    again = episode("nominal", 0)
    other = runs("nominal", [1])[0]
    for key in ("wrench", "tcp_position", "slide_left", "contact_force", "box_lift"):
        np.testing.assert_array_equal(first[key], again[key], err_msg=key)
    assert not np.array_equal(first["wrench"], other["wrench"])
    assert not np.array_equal(first["tcp_position"], other["tcp_position"])


def test_logged_values_are_finite():
    for condition in SKILLS:
        for r in runs(condition, SEEDS[:1]):
            for key, value in r.items():
                if isinstance(value, np.ndarray) and value.dtype.kind == "f":
                    assert np.all(np.isfinite(value)), (condition, key)


# --- 20-seed statistics (slow) ---------------------------------------------------------------
@pytest.mark.slow
def test_twenty_seeds_nominal_and_every_injector(request):
    if "slow" not in (request.config.getoption("markexpr") or ""):
        pytest.skip("20-seed statistics (~4 min on 2 cores): run with -m slow")
    _warm(list(SKILLS), SLOW_SEEDS)
    nominal = runs("nominal", SLOW_SEEDS)
    nominal_peak = max(r["peak_force"] for r in nominal)
    counts = {
        "nominal": sum(nominal_ok(r) for r in nominal),
        "box_missed": sum(missed_ok(r) for r in runs("box_missed", SLOW_SEEDS)),
        "slides_locked": sum(locked_ok(r, nominal_peak) for r in runs("slides_locked", SLOW_SEEDS)),
        "push_free_space": sum(push_ok(r) for r in runs("push_free_space", SLOW_SEEDS)),
        "pull_tensioning": sum(push_ok(r) for r in runs("pull_tensioning", SLOW_SEEDS)),
    }
    assert counts["nominal"] == 20, counts
    assert min(counts.values()) >= 18, counts


def _damage_meter(window_steps: int):
    """The world's damage bookkeeping alone, fed contact forces by hand (no simulation)."""
    from collections import deque

    from robots.box_grasping import BoxGraspingWorld

    meter = object.__new__(BoxGraspingWorld)
    meter.contact_force = meter.sustained_force = meter.peak_force = 0.0
    meter.peak_impact_force = 0.0
    meter._force_window = deque(maxlen=window_steps)
    return meter


def test_damage_counts_a_sustained_force_not_a_one_step_impact():
    meter = _damage_meter(window_steps=10)  # 10 ms at 1 kHz
    for f in [0.0] * 5 + [100.0] + [12.0] * 30:  # a 1 ms, 100 N touch, then a 12 N press
        meter.contact_force = f
        meter._update_damage_measures()
    assert meter.peak_impact_force == 100.0
    assert meter.peak_force == pytest.approx((100.0 + 9 * 12.0) / 10)  # 20.8 N
    assert meter.sustained_force == pytest.approx(12.0)
    for _ in range(10):  # a press that lasts the whole window counts in full
        meter.contact_force = 90.0
        meter._update_damage_measures()
    assert meter.peak_force == pytest.approx(90.0)
