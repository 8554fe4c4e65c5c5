"""The supervisor: what the robot does when the monitor confirms an anomaly.

Policies (the scenario's ``supervisor.type``):

* ``none``: log the decision, keep going (open loop; how the open-loop twin runs).
* ``halt``: a jerk-limited stop from the current state (ruckig's velocity interface, to zero
  velocity), then hold the reached pose with the impedance controller.
* ``retreat``: a jerk-limited motion from the current state to the skill's retreat pose (in the
  skill's object frame; for pouring the bottle upright and lifted off the glass), then hold.
* ``recover``: retreat as ``retreat`` does, then try the skill again (``max_retries`` times at
  most): the executor re-perceives the skill's object, waits until the monitor has judged the
  scene normal for ``settle_time`` s (at the skill's start pose for a restart, at the retreat
  pose in the object's frame as perceived again for a resume), moves to where the retry starts
  (the start the skill's demonstrations share, or the interrupted setpoint for a skill that
  resumes; both in the object frame as perceived again) and runs the skill again as a new
  monitored execution. An anomaly on the last try ends the episode ``aborted`` at the retreat
  pose (the safe pose), as does a scene not judged normal within ``settle_timeout`` s. The
  sequence is :mod:`skills.executor`'s; this module says which policies recover.

On an unfamiliar setup (the monitor's :attr:`~detectors.contracts.Decision.unfamiliar`) the
scenario's ``on_unfamiliar`` decides: ``halt`` (the default) stops as ``halt`` does and ends the
episode, since a retry would meet the same object; ``continue`` lets the experts that are still
competent decide. The ``none`` policy never acts on either.

On a failing sensor (:attr:`~detectors.contracts.Decision.sensor_faults`: the experts it feeds
abstain) the scenario's ``on_sensor_fault`` decides: ``continue`` (the default) goes on with
the sensors that remain, ``halt`` stops as ``halt`` does and ends the episode. When failing
sensors leave no expert that can judge the skill (:attr:`~detectors.contracts.Decision.blind`),
the arm halts whatever ``on_sensor_fault`` says: it would run unwatched.

Motions are planned in Cartesian position plus rotation vector (see :mod:`skills.motion`) from
the last commanded setpoint (pose and twist) when the executor passes it, so the setpoint the
impedance controller tracks stays continuous and a push on the arm is still resisted; else from
the measured TCP pose and twist.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from detectors.competence import describe_all
from detectors.contracts import Decision
from detectors.sensor_health import describe_faults
from skills.library import SkillDefinition
from skills.motion import Halt, MotionLimits, MotionState, MotionTarget, MoveTo
from skills.quaternion import pose_compose
from skills.robot import Robot

# What a confirmed unfamiliar setup may do (SupervisorConfig.on_unfamiliar).
UNFAMILIAR_RESPONSES = ("halt", "continue")
# What a failing sensor may do (SupervisorConfig.on_sensor_fault).
SENSOR_FAULT_RESPONSES = ("continue", "halt")

# A TCP setpoint, base frame: position (m), quaternion (xyzw), linear_velocity (m/s),
# angular_velocity (rad/s); the keyword arguments of the motions' start state (MotionState).
Setpoint = dict[str, np.ndarray]


@dataclass(frozen=True)
class SupervisorConfig:
    """The scenario's ``supervisor:`` section."""

    type: str = field(
        default="none",
        metadata={"doc": "none, halt, retreat or recover (skills.supervisor.POLICIES)"},
    )
    limits: MotionLimits = field(default_factory=MotionLimits)
    hold_time: float = field(
        default=1.0, metadata={"min": 0.0, "doc": "s held after the reaction, before the end"}
    )
    max_retries: int = field(
        default=2,
        metadata={"min": 0, "max": 10, "doc": "recover: tries of a skill after its first one"},
    )
    settle_time: float = field(
        default=1.0,
        metadata={
            "min": 0.0,
            "doc": "recover: s the monitor must judge the scene normal before a retry (at the "
            "skill's start for a restart, the retreat pose above the object found again for a "
            "resume)",
        },
    )
    settle_timeout: float = field(
        default=10.0,
        metadata={
            "min": 0.0,
            "exclusive_min": True,
            "doc": "recover: s to wait for that judgement; longer ends the episode aborted",
        },
    )

    on_unfamiliar: str = field(
        default="halt",
        metadata={
            "doc": "what a confirmed unfamiliar setup (the monitor was never taught this "
            "object or scene, detectors.competence) does: halt (a jerk-limited stop, then "
            "the end; no retry) or continue (the experts still competent decide, the others "
            "abstain and are logged); the none policy never acts",
        },
    )

    on_sensor_fault: str = field(
        default="continue",
        metadata={
            "doc": "what a failing sensor (detectors.sensor_health: the experts it feeds "
            "abstain) does: continue on the sensors that remain, or halt (a jerk-limited stop, "
            "then the end); with no expert left that can judge, the arm halts either way; the "
            "none policy never acts",
        },
    )

    def __post_init__(self) -> None:
        if self.on_sensor_fault not in SENSOR_FAULT_RESPONSES:
            raise ValueError(
                f"on_sensor_fault: unknown response {self.on_sensor_fault!r}; valid: "
                f"{', '.join(SENSOR_FAULT_RESPONSES)}"
            )
        if self.type not in POLICIES:
            raise ValueError(f"type: unknown policy {self.type!r}; valid: {', '.join(POLICIES)}")
        if self.on_unfamiliar not in UNFAMILIAR_RESPONSES:
            raise ValueError(
                f"on_unfamiliar: unknown response {self.on_unfamiliar!r}; valid: "
                f"{', '.join(UNFAMILIAR_RESPONSES)}"
            )


@dataclass(frozen=True)
class HaltCause:
    """Why the supervisor halts on a decision that is not an anomaly, and what it records.

    Attributes:
        who: The expert (an unfamiliar setup) or the sensor (failing sensors) behind it.
        reason: The episode's end reason, e.g. ``"halt on an unfamiliar setup: ..."``.
        unfamiliar: The unfamiliar parts (:func:`detectors.competence.describe_all`), or None.
        sensor_fault: The failing sensors (:func:`detectors.sensor_health.describe_faults`),
            or None.
    """

    who: str
    reason: str
    unfamiliar: str | None = None
    sensor_fault: str | None = None


def halt_cause(decision: Decision, config: SupervisorConfig) -> HaltCause | None:
    """The halt a decision without an anomaly calls for under ``config``: failing sensors
    under ``on_sensor_fault: halt`` or with no expert left that can judge (``blind``), else a
    confirmed unfamiliar setup under ``on_unfamiliar: halt``; None when it calls for none."""
    faults = decision.sensor_faults
    if faults and (decision.blind or config.on_sensor_fault == "halt"):
        what = describe_faults(faults)
        why = "no expert left that can judge" if decision.blind else "a failing sensor"
        return HaltCause(faults[0].sensor, f"halt on {why}: {what}", sensor_fault=what)
    if decision.unfamiliar and config.on_unfamiliar == "halt":
        withheld = [u for u in decision.unfamiliarities if u.withheld]
        parts = withheld or list(decision.unfamiliarities)
        what = describe_all(parts)
        return HaltCause(parts[0].expert, f"halt on an unfamiliar setup: {what}", unfamiliar=what)
    return None


class Motion(Protocol):
    """A reaction trajectory stepped once per control period."""

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]: ...


class Policy(Protocol):
    name: str
    recovers: bool  # after its motion, the executor tries the skill again (recover)

    def react(
        self, robot: Robot, skill: SkillDefinition, setpoint: Setpoint | None = None
    ) -> Motion | None:
        """The motion to run now, or None to keep executing the skill.

        ``setpoint``: the last commanded pose and twist (the motion's start state); None to
        start from the measured state.
        """
        ...


def retreat_pose(robot: Robot, skill: SkillDefinition) -> tuple[np.ndarray, np.ndarray] | None:
    """The skill's retreat pose (base frame: position m, quaternion) in its object's frame as
    the robot perceives it now; None if the skill defines none."""
    if skill.retreat is None:
        return None
    r = skill.retreat
    return pose_compose(*robot.object_pose(skill.object), np.asarray(r.position), r.quaternion())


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
    recovers = False

    def __init__(self, config: SupervisorConfig):
        self.config = config

    def react(self, robot: Robot, skill: SkillDefinition, setpoint=None) -> Motion | None:
        return None


class HaltPolicy:
    """Stop with bounded acceleration and jerk, then hold."""

    name = "halt"
    recovers = False

    def __init__(self, config: SupervisorConfig):
        self.config = config

    def react(self, robot: Robot, skill: SkillDefinition, setpoint=None) -> Motion | None:
        state = _start_state(robot, setpoint)
        return Halt(MotionState(**state), limits=self.config.limits, dt=robot.control_period)


class RetreatPolicy:
    """Move to the skill's retreat pose (object frame); halt if the skill defines none."""

    name = "retreat"
    recovers = False

    def __init__(self, config: SupervisorConfig):
        self.config = config

    def react(self, robot: Robot, skill: SkillDefinition, setpoint=None) -> Motion | None:
        state = _start_state(robot, setpoint)
        target = retreat_pose(robot, skill)
        if target is None:
            return Halt(MotionState(**state), limits=self.config.limits, dt=robot.control_period)
        return MoveTo(
            MotionState(**state),
            MotionTarget(*target),
            limits=self.config.limits,
            dt=robot.control_period,
        )


class RecoverPolicy(RetreatPolicy):
    """Retreat, then let the executor retry the skill (see the module docstring)."""

    name = "recover"
    recovers = True


POLICIES: dict[str, type] = {
    "none": NonePolicy,
    "halt": HaltPolicy,
    "retreat": RetreatPolicy,
    "recover": RecoverPolicy,
}


def make_policy(config: SupervisorConfig) -> Policy:
    """The policy named by ``config.type`` (validated when the configuration was made)."""
    return POLICIES[config.type](config)
