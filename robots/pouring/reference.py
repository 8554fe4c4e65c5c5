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
from skills.quaternion import quat_error, quat_from_rotvec, quat_multiply

TickHook = Callable[[TaskWorld, str, float], None]


def sample_all(
    motion: ReferenceMotion, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`ReferenceMotion.sample` for many times at once (same equations, batched):
    positions (n, 3), quaternions (n, 4), twists (n, 6). Sampling per step costs more than
    the physics."""
    pts = motion.waypoints
    t_knots = np.array([w.t for w in pts])
    t = np.clip(times, 0.0, motion.duration)
    i = np.clip(np.searchsorted(t_knots, t, side="right"), 1, len(pts) - 1)
    pa = np.array([w.position for w in pts])
    qa = np.array([w.quaternion for w in pts])
    span = t_knots[i] - t_knots[i - 1]
    u = np.clip((t - t_knots[i - 1]) / span, 0.0, 1.0)
    h = 10 * u**3 - 15 * u**4 + 6 * u**5
    dh = 30 * u**2 - 60 * u**3 + 30 * u**4
    rotvec = quat_error(qa[i], qa[i - 1])
    pos = pa[i - 1] + (pa[i] - pa[i - 1]) * h[:, None]
    quat = quat_multiply(quat_from_rotvec(rotvec * h[:, None]), qa[i - 1])
    twist = np.concatenate(
        ((pa[i] - pa[i - 1]) * (dh / span)[:, None], rotvec * (dh / span)[:, None]), axis=1
    )
    end = times >= motion.duration
    pos[end], quat[end], twist[end] = pa[-1], qa[-1], 0.0
    return pos, quat, twist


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
        positions, quats, twists = sample_all(motion, np.arange(n) * dt)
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
