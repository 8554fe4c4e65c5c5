"""The supervisor's reaction as environment actions: a jerk-limited halt or retreat, then a
hold at rest, each step's setpoint taking the policy's place.

The motion is the supervisor's (:mod:`skills.motion`, ruckig): it starts from the last
commanded setpoint (pose and twist, ``obs["setpoint"]``), so the setpoint the controller tracks
stays continuous, and is sampled once per environment step; each action carries the motion's
pose and twist at the step's start, which the environment moves on to first order within the
step. ``retreat`` goes to the skill's retreat pose in its object's frame as the robot perceives
it (``obs["objects"]``), ``halt`` stops where the motion's limits allow; after the motion the
arm holds at rest for the supervisor's ``hold_time`` s, and then the reaction is over.

The executor reacts at the control step after the confirming tick; here the reaction begins
with the environment step after it, up to one step (10 ms at 100 Hz) later.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from demo.envs.spaces import make_action
from skills.library import SkillDefinition
from skills.motion import Halt, MotionState, MotionTarget, MoveTo
from skills.quaternion import pose_compose
from skills.supervisor import SupervisorConfig

REACTIONS = ("halt", "retreat")


class Reaction:
    """One reaction, stepped once per environment step.

    Args:
        kind: ``halt`` or ``retreat`` (a skill without a retreat pose halts).
        skill: The skill it interrupts.
        obs: The observation it starts from (``setpoint``, ``objects``).
        supervisor: The motion limits and ``hold_time``.
        period: s per environment step.
    """

    def __init__(
        self,
        kind: str,
        skill: SkillDefinition,
        obs: Mapping[str, Any],
        supervisor: SupervisorConfig,
        period: float,
    ) -> None:
        if kind not in REACTIONS:
            raise ValueError(f"reaction: {kind!r}; valid: {', '.join(REACTIONS)}")
        sp = obs["setpoint"]
        start = MotionState(sp[:3].copy(), sp[3:7].copy(), sp[7:10].copy(), sp[10:13].copy())
        self._action = make_action(sp[:3], sp[3:7], sp[7:13])  # the first step: the start itself
        target = _retreat_pose(skill, obs) if kind == "retreat" else None
        if target is None:
            self.motion = Halt(start, limits=supervisor.limits, dt=period)
        else:
            self.motion = MoveTo(start, MotionTarget(*target), limits=supervisor.limits, dt=period)
        self._hold_steps = round(supervisor.hold_time / period)
        self._moving = True

    @property
    def over(self) -> bool:
        """The motion and the hold after it are done."""
        return not self._moving and self._hold_steps <= 0

    def next_action(self) -> dict[str, Any]:
        """This step's setpoint: the motion's state at the step's start, then the held pose."""
        current = self._action
        if self._moving:
            p, q, v, w, finished = self.motion.step()
            self._action = make_action(p, q, np.concatenate((v, w)))
            if finished:
                self._moving = False
                self._action = make_action(p, q)  # at rest from the next step on
        else:
            self._hold_steps -= 1
        return current


def _retreat_pose(
    skill: SkillDefinition, obs: Mapping[str, Any]
) -> tuple[np.ndarray, np.ndarray] | None:
    """The skill's retreat pose (world frame) in its object's frame as perceived; None if it
    defines none."""
    if skill.retreat is None:
        return None
    frame = obs["objects"][skill.object]
    r = skill.retreat
    return pose_compose(frame[:3], frame[3:], np.asarray(r.position), r.quaternion())
