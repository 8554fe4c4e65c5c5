"""The supervisor: what the robot does when the monitor confirms an anomaly.

Policies (the scenario's ``supervisor.type``):

* ``none``: log the decision, keep going (open loop; how the open-loop twin runs).
* ``halt``: a jerk-limited stop from the current state (ruckig's velocity interface, to zero
  velocity), then hold the reached pose with the impedance controller.
* ``retreat``: a jerk-limited motion from the current state to the skill's retreat pose (in the
  skill's object frame; for pouring the bottle upright and lifted off the glass), then hold.

Motions are planned in Cartesian position plus rotation vector (see :mod:`skills.motion`) from
the last commanded setpoint (pose and twist) when the executor passes it, so the setpoint the
impedance controller tracks stays continuous and a push on the arm is still resisted; else from
the measured TCP pose and twist.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from skills.library import SkillDefinition
from skills.motion import Halt, MotionLimits, MoveTo
from skills.quaternion import pose_compose
from skills.robot import Robot

# A TCP setpoint, base frame: position (m), quaternion (xyzw), linear_velocity (m/s),
# angular_velocity (rad/s); the keyword arguments of the motions' start state.
Setpoint = dict[str, np.ndarray]


@dataclass(frozen=True)
class SupervisorConfig:
    """The scenario's ``supervisor:`` section."""

    type: str = field(
        default="none", metadata={"doc": "none, halt or retreat (skills.supervisor.POLICIES)"}
    )
    limits: MotionLimits = field(default_factory=MotionLimits)
    hold_time: float = field(
        default=1.0, metadata={"min": 0.0, "doc": "s held after the reaction, before the end"}
    )

    def __post_init__(self) -> None:
        if self.type not in POLICIES:
            raise ValueError(f"type: unknown policy {self.type!r}; valid: {', '.join(POLICIES)}")


class Motion(Protocol):
    """A reaction trajectory stepped once per control period."""

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]: ...


class Policy(Protocol):
    name: str

    def react(
        self, robot: Robot, skill: SkillDefinition, setpoint: Setpoint | None = None
    ) -> Motion | None:
        """The motion to run now, or None to keep executing the skill.

        ``setpoint``: the last commanded pose and twist (the motion's start state); None to
        start from the measured state.
        """
        ...


def _start_state(robot: Robot, setpoint: Setpoint | None) -> Setpoint:
    if setpoint is not None:
        return dict(setpoint)
    p, q = robot.tcp_pose()
    twist = robot.tcp_twist()
    return {
        "position": p,
        "quaternion": q,
        "linear_velocity": twist[:3],
        "angular_velocity": twist[3:],
    }


class NonePolicy:
    """Open loop: decisions are logged, nothing is done."""

    name = "none"

    def __init__(self, config: SupervisorConfig):
        self.config = config

    def react(self, robot: Robot, skill: SkillDefinition, setpoint=None) -> Motion | None:
        return None


class HaltPolicy:
    """Stop with bounded acceleration and jerk, then hold."""

    name = "halt"

    def __init__(self, config: SupervisorConfig):
        self.config = config

    def react(self, robot: Robot, skill: SkillDefinition, setpoint=None) -> Motion | None:
        state = _start_state(robot, setpoint)
        return Halt(**state, limits=self.config.limits, dt=robot.control_period)


class RetreatPolicy:
    """Move to the skill's retreat pose (object frame); halt if the skill defines none."""

    name = "retreat"

    def __init__(self, config: SupervisorConfig):
        self.config = config

    def react(self, robot: Robot, skill: SkillDefinition, setpoint=None) -> Motion | None:
        state = _start_state(robot, setpoint)
        if skill.retreat is None:
            return Halt(**state, limits=self.config.limits, dt=robot.control_period)
        p_obj, q_obj = robot.object_pose(skill.object)
        target_p, target_q = pose_compose(
            p_obj, q_obj, np.asarray(skill.retreat.position), skill.retreat.quaternion()
        )
        return MoveTo(
            **state,
            target_position=target_p,
            target_quaternion=target_q,
            limits=self.config.limits,
            dt=robot.control_period,
        )


POLICIES: dict[str, type] = {"none": NonePolicy, "halt": HaltPolicy, "retreat": RetreatPolicy}


def make_policy(config: SupervisorConfig) -> Policy:
    """The policy named by ``config.type`` (validated when the configuration was made)."""
    return POLICIES[config.type](config)
