"""Scripted reference execution of a task's skills (keyframes from the task YAML).

Per skill: ``robot.set_gains(skill.stiffness)``, then a minimum-jerk
:class:`skills.keyframes.ReferenceMotion` from the TCP pose at the skill start through the
keyframes in the skill's object frame, sampled every control step into ``robot.command`` +
``robot.step``; every monitor tick ``world.on_tick(skill.id, progress)`` with
``progress = t / duration`` and one log row (time, skill, progress, ground truth, wrench, TCP
pose and the world's ``log_values``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from robots.task_world import TaskWorld
from skills.keyframes import ReferenceMotion
from skills.library import SkillDefinition


@dataclass
class ReferenceRun:
    """One executed episode: per-tick rows and the world's verdicts at the end."""

    t: list[float] = field(default_factory=list)
    skill: list[str] = field(default_factory=list)
    progress: list[float] = field(default_factory=list)
    ground_truth: list[bool] = field(default_factory=list)
    wrench: list[np.ndarray] = field(default_factory=list)  # (6,) N, Nm, base frame
    tcp_position: list[np.ndarray] = field(default_factory=list)  # (3,) m, base frame
    tcp_quaternion: list[np.ndarray] = field(default_factory=list)  # (4,) xyzw, base frame
    values: dict[str, list[float]] = field(default_factory=dict)
    success: bool = False
    harm: dict[str, float] = field(default_factory=dict)

    def array(self, key: str) -> np.ndarray:
        """A logged world value over the ticks."""
        return np.asarray(self.values[key])

    def mask(self, skill: str) -> np.ndarray:
        """Ticks belonging to ``skill``."""
        return np.asarray(self.skill) == skill

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Everything as arrays (for equality checks and .npz logs)."""
        out = {
            "t": np.asarray(self.t),
            "progress": np.asarray(self.progress),
            "ground_truth": np.asarray(self.ground_truth),
            "wrench": np.asarray(self.wrench),
            "tcp_position": np.asarray(self.tcp_position),
            "tcp_quaternion": np.asarray(self.tcp_quaternion),
        }
        out.update({k: np.asarray(v) for k, v in self.values.items()})
        return out


def run_reference(
    world: TaskWorld, skills: Sequence[SkillDefinition], settle: float = 0.0
) -> ReferenceRun:
    """Execute ``skills`` in order with their scripted keyframes; returns the per-tick log.

    Args:
        world: A freshly built task world.
        skills: The skills (e.g. ``load_task("box_grasping").skills``).
        settle: Seconds to hold the last pose after the last skill (logged as its progress 1).
    """
    robot = world.robot
    rates = world.world.rates
    dt = 1.0 / rates.control_hz
    per_tick = rates.control_steps_per_monitor
    run = ReferenceRun()

    def record(skill_id: str, progress: float) -> None:
        world.on_tick(skill_id, progress)
        run.t.append(world.time)
        run.skill.append(skill_id)
        run.progress.append(progress)
        run.ground_truth.append(bool(world.ground_truth()))
        run.wrench.append(robot.wrench())
        pos, quat = robot.tcp_pose()
        run.tcp_position.append(pos)
        run.tcp_quaternion.append(quat)
        for k, v in world.log_values().items():
            run.values.setdefault(k, []).append(float(v))

    for skill in skills:
        robot.set_gains(np.asarray(skill.stiffness, float))
        keyframes = [(k.t, np.asarray(k.position, float), k.quaternion()) for k in skill.keyframes]
        motion = ReferenceMotion.from_keyframes(
            start=robot.tcp_pose(),
            keyframes=keyframes,
            object_pose=robot.object_pose(skill.object),
        )
        steps = int(round(motion.duration / dt))
        for i in range(steps):
            if i % per_tick == 0:
                record(skill.id, min(i * dt / motion.duration, 1.0))
            p, q, twist = motion.sample((i + 1) * dt)
            robot.command(p, q, twist)
            robot.step()
    if skills:
        for i in range(int(round(settle / dt))):
            if i % per_tick == 0:
                record(skills[-1].id, 1.0)
            robot.step()
        record(skills[-1].id, 1.0)
    run.success = world.success()
    run.harm = world.harm()
    return run
