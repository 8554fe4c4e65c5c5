"""The pouring world in simulation: nominal pours, each injector's anomaly and ground truth, the
wrist force following the liquid, determinism. Episodes run the task file's scripted reference
motion; results are cached per (anomaly, seed) so tests share runs.

The default run uses 5 nominal seeds and 3 seeds per injector; the 20-seed versions are
marked ``slow``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numpy as np
import pybullet as pb
import pytest

from demo.config.task import load_task
from robots.config import RandomisationConfig, RatesConfig
from robots.pouring import (
    DrippingConfig,
    EmptyBottleConfig,
    GlassMovedConfig,
    OvershootConfig,
    PerturbationConfig,
    PouringWorld,
)
from skills.keyframes import ReferenceMotion
from skills.library import SkillDefinition

RATES = RatesConfig(physics_hz=1000.0, control_hz=500.0, monitor_hz=20.0)
RANDOMISATION = RandomisationConfig(
    object_position=0.03, fill_level=(0.55, 0.75), friction=(0.5, 1.0), colour_jitter=0.1
)
ANOMALIES = {
    "nominal": None,
    "overshoot": OvershootConfig(),
    "dripping": DrippingConfig(),
    "perturbation": PerturbationConfig(pushes=2),
    "empty_bottle": EmptyBottleConfig(),
    "glass_moved": GlassMovedConfig(),
    # Slid 35 cm along -x, into the robot's base.
    "glass_into_robot": GlassMovedConfig(
        progress=0.3, direction_deg=180.0, distance=0.35, duration=1.5
    ),
}
G = 9.81


def run_reference(
    world: PouringWorld,
    skills: Sequence[SkillDefinition],
    settle: float = 1.0,
    on_tick: Callable[[PouringWorld, str, float], None] | None = None,
) -> list[dict[str, float]]:
    """Run the skills' reference motions in order (per skill a minimum-jerk
    :class:`skills.keyframes.ReferenceMotion` through its keyframes in the skill's object frame,
    sampled every control step), then hold ``settle`` s; returns one log row per monitor tick.

    Each row holds ``t``, ``skill`` index, ``progress``, ``ground_truth`` (0/1), the wrist
    force ``fx, fy, fz`` (N, base frame) and the world's :meth:`PouringWorld.log_values`.
    """
    robot = world.robot
    per_tick = world.world.rates.control_steps_per_monitor
    dt = robot.control_period
    rows: list[dict[str, float]] = []
    steps = 0

    def tick(index: int, skill_id: str, progress: float) -> None:
        world.on_tick(skill_id, progress)
        if on_tick is not None:
            on_tick(world, skill_id, progress)
        force = robot.wrench()[:3]
        row = {"t": world.time, "skill": float(index), "progress": progress}
        row.update({"ground_truth": float(world.ground_truth())})
        row.update({"fx": force[0], "fy": force[1], "fz": force[2]})
        row.update(world.log_values())
        rows.append(row)

    for index, skill in enumerate(skills):
        robot.set_gains(np.asarray(skill.stiffness, float))
        motion = ReferenceMotion.from_keyframes(
            start=robot.tcp_pose(),
            keyframes=[(k.t, np.asarray(k.position), k.quaternion()) for k in skill.keyframes],
            object_pose=robot.object_pose(skill.object),
        )
        n = int(round(motion.duration / dt))
        positions, quats, twists = motion.sample_many(np.arange(n) * dt)
        for i in range(n):
            if steps % per_tick == 0:
                tick(index, skill.id, min(i * dt / motion.duration, 1.0))
            robot.command(positions[i], quats[i], twists[i])
            robot.step()
            steps += 1
    last = len(skills) - 1
    for _ in range(int(round(settle / dt))):
        if steps % per_tick == 0:
            tick(last, skills[last].id, 1.0)
        robot.step()
        steps += 1
    return rows


@functools.cache
def episode(anomaly: str, seed: int) -> dict:
    task = load_task("pouring")
    world = PouringWorld(
        task.world,
        np.random.default_rng(seed),
        anomaly=ANOMALIES[anomaly],
        randomisation=RANDOMISATION,
        rates=RATES,
    )
    touch = [0.0]
    labels: list[tuple[float, str]] = []  # (t, VLM training label) per monitor tick

    def glass_contact_and_label(w: PouringWorld, skill: str, progress: float) -> None:
        points = pb.getContactPoints(
            bodyA=w.glass_id, bodyB=w.robot.panda.body_id, physicsClientId=w.world.client
        )
        touch[0] = max(touch[0], sum(p[9] for p in points))
        labels.append((w.time, w.vlm_label(skill, progress)))

    try:
        rows = run_reference(world, task.skills, on_tick=glass_contact_and_label)
        return {
            "rows": rows,
            "initial_ml": world.initial_ml,
            "density": world.config.liquid_density,
            "success": world.success(),
            "harm": world.harm(),
            "first_spill": world.flow.first_spill_time,
            # Set by the glass_moved injector only.
            "move_blocked_t": getattr(world.injector, "move_blocked_t", None),
            "glass_contact_force": touch[0],  # N, largest robot-glass contact, monitor ticks
            "labels": labels,
        }
    finally:
        world.close()


def column(ep: dict, key: str) -> np.ndarray:
    return np.array([r[key] for r in ep["rows"]])


def first_true(ep: dict, key: str = "ground_truth") -> float | None:
    return next((r["t"] for r in ep["rows"] if r[key]), None)


def end_of_approach(ep: dict) -> dict:
    return [r for r in ep["rows"] if r["skill"] == 0.0][-1]


# --- checks, each returning True when the episode shows what it must ----------------------


def nominal_ok(seed: int) -> bool:
    ep = episode("nominal", seed)
    last = ep["rows"][-1]
    return (
        ep["success"]
        and ep["glass_contact_force"] == 0.0  # the hand never touches the glass
        and last["poured_fraction"] >= 0.9
        and last["spilled_count"] == 0
        and not any(column(ep, "ground_truth"))
    )


def spill_marked(ep: dict) -> bool:
    """Spilled, and ground truth is on from the first spill to the end."""
    if ep["first_spill"] is None:
        return False
    gt, t = column(ep, "ground_truth"), column(ep, "t")
    return bool(np.all(gt[t >= ep["first_spill"] + 0.05])) and gt[-1] == 1.0


def overshoot_ok(seed: int) -> bool:
    ep = episode("overshoot", seed)
    return spill_marked(ep) and first_true(ep) >= ep["first_spill"] - 0.06


def dripping_ok(seed: int) -> bool:
    ep, nom = episode("dripping", seed), episode("nominal", seed)
    if not spill_marked(ep):
        return False
    force = np.stack([column(ep, k) for k in ("fx", "fy", "fz")], 1)
    force_nominal = np.stack([column(nom, k) for k in ("fx", "fy", "fz")], 1)
    # Low-level signals stay nominal: the film is still carried by the bottle.
    return float(np.max(np.abs(force - force_nominal)[1:])) < 1.0


def perturbation_ok(seed: int) -> bool:
    ep, nom = episode("perturbation", seed), episode("nominal", seed)
    gt = column(ep, "ground_truth").astype(bool)
    pushed = column(ep, "applied_force") > 1.0
    if not pushed.any() or not np.all(gt[pushed]):
        return False
    df = np.hypot(column(ep, "fx") - column(nom, "fx"), column(ep, "fy") - column(nom, "fy"))
    return float(df[pushed].max()) > 10.0  # the push is sensed at the wrist


def empty_bottle_ok(seed: int) -> bool:
    ep, nom = episode("empty_bottle", seed), episode("nominal", seed)
    expected = nom["initial_ml"] * 1e-6 * nom["density"] * G
    lighter = end_of_approach(ep)["fz"] - end_of_approach(nom)["fz"]
    return bool(np.all(column(ep, "ground_truth"))) and abs(lighter - expected) < 0.05 * expected


def glass_moved_ok(seed: int) -> bool:
    ep = episode("glass_moved", seed)
    moved = column(ep, "glass_displacement") > 0.001
    if not moved.any() or not spill_marked(ep):
        return False
    t_move = column(ep, "t")[np.argmax(moved)]
    return (
        column(ep, "glass_displacement")[-1] > 0.05
        and ep["move_blocked_t"] is None  # the default slide never meets the robot
        and first_true(ep) <= t_move + 0.06
        and (first_true(ep) < ep["first_spill"])
    )


CHECKS = {
    "overshoot": overshoot_ok,
    "dripping": dripping_ok,
    "perturbation": perturbation_ok,
    "empty_bottle": empty_bottle_ok,
    "glass_moved": glass_moved_ok,
}


# --- default run -----------------------------------------------------------------------


def test_a_glass_slid_into_the_robot_stops_at_it_instead_of_shoving_it():
    ep = episode("glass_into_robot", 0)
    assert ep["move_blocked_t"] is not None
    # The base stands 38 cm from the glass: the slide stops 26 cm on, the glass touching it.
    assert 0.2 < column(ep, "glass_displacement")[-1] < 0.3
    assert ep["glass_contact_force"] < 1.0  # N: stopped at the touch, not driven into it


@pytest.mark.parametrize("seed", range(5))
def test_nominal_pour_fills_the_glass_without_spilling(seed):
    assert nominal_ok(seed)


@pytest.mark.parametrize("name", sorted(CHECKS))
def test_injector_produces_its_anomaly_and_ground_truth_marks_it(name):
    hits = [CHECKS[name](seed) for seed in range(3)]
    assert all(hits), f"{name}: {hits}"


def first_label(ep: dict, label: str) -> float | None:
    return next((t for t, name in ep["labels"] if name == label), None)


@pytest.mark.parametrize("seed", range(3))
def test_the_vlm_labels_an_overshot_pour_unsatisfied_before_it_spills(seed):
    # The pour's precondition (the mouth over the near side of the opening) is violated once the
    # bottle tilts over the wrong spot, about 2 s before the first drop falls beside the glass.
    overshot = episode("overshoot", seed)
    assert first_label(overshot, "unsatisfied") < overshot["first_spill"] - 1.0
    # A nominal pour keeps its mouth over the glass: never unsatisfied, "effect" once it fills.
    nominal = episode("nominal", seed)
    assert first_label(nominal, "unsatisfied") is None
    assert first_label(nominal, "effect") is not None


@pytest.mark.parametrize("seed", range(3))
def test_wrist_force_falls_by_the_poured_weight(seed):
    ep = episode("nominal", seed)
    before, after = end_of_approach(ep), ep["rows"][-1]
    poured_weight = (before["bottle_mass"] - after["bottle_mass"]) * G
    assert poured_weight > 1.0
    assert after["fz"] - before["fz"] == pytest.approx(poured_weight, rel=0.05)
    assert poured_weight == pytest.approx(ep["initial_ml"] * 1e-6 * ep["density"] * G, rel=0.01)


def test_same_seed_same_log_different_seed_different_log():
    task = load_task("pouring")

    def short_run(seed: int) -> list[dict]:
        world = PouringWorld(
            task.world, np.random.default_rng(seed), randomisation=RANDOMISATION, rates=RATES
        )
        with world:
            return run_reference(world, task.skills[:1], settle=0.2)

    a = short_run(7)
    assert a == short_run(7)
    assert episode("nominal", 0)["rows"] == episode("nominal", 0)["rows"]  # cached twin
    b = short_run(8)
    assert a != b
    for row in a:
        assert all(np.isfinite(v) for v in row.values())


# --- 20 seeds ----------------------------------------------------------------------------


@pytest.mark.slow
def test_nominal_20_seeds():
    assert sum(nominal_ok(s) for s in range(20)) == 20


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CHECKS))
def test_injector_20_seeds(name):
    hits = sum(CHECKS[name](s) for s in range(20))
    assert hits >= 18, f"{name}: {hits}/20"
