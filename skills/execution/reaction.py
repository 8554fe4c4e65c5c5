"""The supervisor's reaction to an anomaly: its motion, then the end or a retry.

On an anomaly in the skill or settle phase the policy plans a motion from the last commanded
setpoint. The executor's ``on_reaction`` hook may branch the run there (True: this branch goes
on open loop, under the ``none`` policy from then on). Otherwise the motion replaces the DMP;
ticks go on in the reaction phase. After it, a recovering policy hands the skill back to be
tried again (an :class:`~skills.execution.reports.Interruption` with the interrupted setpoint in
the object's frame, so a retry can follow a moved object); any other policy ends the episode
``halted`` after ``hold_time`` s at rest. An unfamiliar setup under ``on_unfamiliar: halt``
stops as the halt policy does and ends the episode ``halted``; so do failing sensors under
``on_sensor_fault: halt``, or whenever they leave no expert that can judge.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from detectors.contracts import Decision
from skills.execution.control import ControlLoop, Result
from skills.execution.reports import Interruption
from skills.library import SkillDefinition
from skills.supervisor import (
    HaltCause,
    HaltPolicy,
    NonePolicy,
    Policy,
    SupervisorConfig,
    halt_cause,
)


class Reactor:
    """Runs the policy's reaction to an anomaly: the loop's
    :class:`~skills.execution.control.AnomalyResponse`.

    Args:
        policy: The supervisor policy.
        supervisor: Its settings (for the open-loop policy a branch switches to).
        on_reaction: The branch hook (``ExecutorSettings.on_reaction``), or None.

    Attributes:
        policy: The policy in force (``none`` once the run was branched open loop).
    """

    def __init__(
        self,
        policy: Policy,
        supervisor: SupervisorConfig,
        on_reaction: Callable[[], bool] | None,
    ) -> None:
        self.policy = policy
        self.supervisor = supervisor
        self.on_reaction = on_reaction

    def __call__(
        self,
        loop: ControlLoop,
        skill: SkillDefinition,
        progress: float,
        decision: Decision,
        q_ref: np.ndarray,
    ) -> Result:
        """React to ``decision`` (an anomaly, else failing sensors, else an unfamiliar setup)
        during ``skill`` at ``progress``; None when the policy does nothing or the run goes on
        open loop."""
        if not decision.anomaly:
            cause = halt_cause(decision, self.supervisor)
            if cause is None:
                return None
            return self._halt(loop, skill, progress, decision, q_ref, cause)
        motion = self.policy.react(loop.robot, skill, loop.commander.setpoint)
        if motion is None:
            return None
        if self._branched():
            return None
        t_react = loop.robot.time()
        loop.tally.record_reaction(t_react, decision.expert)
        interrupted, interrupted_twist = loop.commander.in_frame(
            loop.robot.object_pose(skill.object)
        )
        result = loop.follow(motion, skill, progress, "reaction", q_ref)
        if result is not None:
            return result
        if self.policy.recovers:
            return Interruption(decision, t_react, progress, interrupted, interrupted_twist)
        return loop.end_at_rest(
            skill,
            progress,
            "halted",
            f"{self.policy.name} on an anomaly flagged by {decision.expert}",
            decision,
        )

    def _halt(
        self,
        loop: ControlLoop,
        skill: SkillDefinition,
        progress: float,
        decision: Decision,
        q_ref: np.ndarray,
        cause: HaltCause,
    ) -> Result:
        """A jerk-limited stop and the end at rest (``halted``, the cause in the reason), for a
        cause a retry would meet again (:func:`skills.supervisor.halt_cause`); None under the
        ``none`` policy or where the run goes on open loop."""
        if self.policy.name == "none" or self._branched():
            return None
        motion = HaltPolicy(self.supervisor).react(loop.robot, skill, loop.commander.setpoint)
        loop.tally.record_reaction(
            loop.robot.time(), cause.who, cause.unfamiliar, cause.sensor_fault
        )
        result = loop.follow(motion, skill, progress, "reaction", q_ref)
        if result is not None:
            return result
        return loop.end_at_rest(skill, progress, "halted", cause.reason, decision)

    def _branched(self) -> bool:
        """Whether the branch hook forked the run here (this branch then goes on open loop,
        under the ``none`` policy)."""
        if self.on_reaction is not None and self.on_reaction():
            self.policy = NonePolicy(self.supervisor)
            return True
        return False
