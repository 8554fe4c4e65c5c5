"""Scripted execution of a task's reference motion (keyframes) on a task world, for tests and
demonstrations: per skill a minimum-jerk :class:`skills.keyframes.ReferenceMotion` through the
keyframes in the skill's object frame, sampled every control step, with the world's monitor-tick
callback."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from robots.task_world import TaskWorld
from skills.keyframes import ReferenceMotion
from skills.library import SkillDefinition

TickHook = Callable[[TaskWorld, str, float], None]


def run_reference(
    world: TaskWorld,
    skills: Sequence[SkillDefinition],
    settle: float = 1.0,
    on_tick: TickHook | None = None,
) -> list[dict[str, float]]:
    """Run the skills in order, then hold ``settle`` s; returns one log row per monitor tick.

    Each row holds ``t``, ``skill`` index, ``progress``, ``ground_truth`` (0/1), the wrist
    force ``fx, fy, fz`` (N, base frame) and the world's :meth:`TaskWorld.log_values`.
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
