"""Kinesthetic-style demonstrations: a task's scripted reference motion, performed like a person.

Each skill's keyframes (object frame) are performed through :class:`ReferenceMotion` with
human-like variability drawn from the episode's generator:

* timing: all keyframe times of a skill scaled by ``1 + U(-timing, +timing)``;
* spatial: each keyframe shifted by a Gaussian offset (std ``offset`` m per axis); the
  minimum-jerk segments make the offsets smooth;
* pauses: with probability ``pause_probability`` per keyframe, a hold of ``U(0, pause_max)`` s.

While the robot moves, the equilibrium (commanded) trajectory is sampled for DMP learning and
the monitor's feature groups are recorded every monitor tick, with progress defined as for the
DMP (elapsed time over the skill's duration).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from skills.dmp import Demonstration
from skills.features import compute_features
from skills.keyframes import ReferenceMotion, Waypoint
from skills.library import SkillDefinition
from skills.robot import Robot

TickCallback = Callable[[str, float, dict], None]


@dataclass(frozen=True)
class Variability:
    """How much a demonstrator varies between demonstrations."""

    timing: float = field(default=0.15, metadata={"min": 0.0, "max": 0.5})
    offset: float = field(default=0.003, metadata={"min": 0.0, "max": 0.05, "doc": "m"})
    pause_probability: float = field(default=0.3, metadata={"min": 0.0, "max": 1.0})
    pause_max: float = field(default=0.3, metadata={"min": 0.0, "doc": "s"})


NO_VARIABILITY = Variability(timing=0.0, offset=0.0, pause_probability=0.0)


@dataclass
class SkillRecord:
    """What one demonstrated skill produced.

    Attributes:
        skill: Skill id.
        object_pose: Pose (base frame) of the skill's object frame when it started.
        times: Sample times (s from the skill start) of the trajectory.
        positions: Equilibrium TCP positions (T, 3), base frame, m (measured pose plus the
            stiffness-scaled contact force: what the demonstrator's motion commands).
        quaternions: Equilibrium TCP orientations (T, 4), xyzw.
        features: Feature groups per monitor tick, ``{group: (N, d)}``.
    """

    skill: str
    object_pose: tuple[np.ndarray, np.ndarray]
    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    features: dict[str, np.ndarray]

    def demonstration(self) -> Demonstration:
        """The TCP trajectory as a DMP demonstration (base frame)."""
        return Demonstration(self.times, self.positions, self.quaternions)


def _varied_motion(
    robot: Robot, skill: SkillDefinition, rng: np.random.Generator, v: Variability
) -> ReferenceMotion:
    scale = 1.0 + rng.uniform(-v.timing, v.timing) if v.timing else 1.0
    keys = [(k.t, np.asarray(k.position, float), k.quaternion()) for k in skill.keyframes]
    offsets = [rng.normal(0.0, v.offset, 3) if v.offset else np.zeros(3) for _ in keys]
    motion = ReferenceMotion.from_keyframes(
        robot.tcp_pose(), keys, robot.object_pose(skill.object), scale, offsets
    )
    if not (v.pause_probability and v.pause_max):
        return motion
    points, shift = [motion.waypoints[0]], 0.0
    for wp in motion.waypoints[1:]:
        moved = Waypoint(wp.t + shift, wp.position, wp.quaternion)
        points.append(moved)
        if rng.uniform() < v.pause_probability:
            pause = rng.uniform(0.05, v.pause_max) if v.pause_max > 0.05 else v.pause_max
            shift += pause
            points.append(Waypoint(moved.t + pause, wp.position, wp.quaternion))
    return ReferenceMotion(points)


def perform_reference(
    robot: Robot,
    skills: Sequence[SkillDefinition],
    rng: np.random.Generator,
    variability: Variability = NO_VARIABILITY,
    control_steps_per_tick: int = 50,
    sample_period: float = 0.01,
    settle_time: float = 0.5,
    on_tick: Sequence[TickCallback] = (),
) -> list[SkillRecord]:
    """Perform every skill's reference motion on ``robot``; one :class:`SkillRecord` each.

    ``on_tick`` callbacks get ``(skill_id, progress, features)`` every monitor tick, before the
    features are stored (the world's timed events and data collectors hook in here). After
    the last skill the pose is held for ``settle_time`` s (ticks go on, progress 1).
    """
    dt = robot.control_period
    steps_per_tick = max(1, int(control_steps_per_tick))
    steps_per_sample = max(1, round(sample_period / dt))
    records = []
    step = 0
    for index, skill in enumerate(skills):
        robot.set_gains(np.asarray(skill.stiffness))
        object_pose = robot.object_pose(skill.object)
        motion = _varied_motion(robot, skill, rng, variability)
        q_ref = skill.keyframes[0].quaternion()
        hold = settle_time if index == len(skills) - 1 else 0.0
        n_steps = round((motion.duration + hold) / dt)
        times, positions, quats = [], [], []
        ticks: dict[str, list[np.ndarray]] = {}
        setpoints = motion.sample_many(np.arange(n_steps + 1) * dt)
        force_at_start = None  # force_change's reference: the skill's first tick (as executed)
        for i in range(n_steps + 1):
            t = i * dt
            p_d, q_d, twist = setpoints[0][i], setpoints[1][i], setpoints[2][i]
            if i % steps_per_sample == 0 and t <= motion.duration + 1e-9:
                # The equilibrium pose, not the measured one: in contact the springs hold the
                # TCP short of it, and a DMP learned from the measured path would replay short
                # again (kinesthetic teaching records x + K^-1 f_ext, the same pose).
                times.append(t)
                positions.append(p_d)
                quats.append(q_d)
            if i == n_steps:
                break
            robot.command(p_d, q_d, twist)
            robot.step()
            step += 1
            if step % steps_per_tick == 0:
                progress = min(1.0, (t + dt) / motion.duration)
                feats = compute_features(
                    robot, skill.features_frame, q_ref, progress, force_at_start
                )
                if force_at_start is None:
                    force_at_start = feats["force"].copy()
                for callback in on_tick:
                    callback(skill.id, progress, feats)
                for name, value in feats.items():
                    ticks.setdefault(name, []).append(value)
        records.append(
            SkillRecord(
                skill=skill.id,
                object_pose=object_pose,
                times=np.asarray(times),
                positions=np.asarray(positions),
                quaternions=np.asarray(quats),
                features={k: np.asarray(v) for k, v in ticks.items()},
            )
        )
    return records
