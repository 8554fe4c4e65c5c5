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

from detectors.competence import describe_all
from detectors.contracts import Decision
from detectors.sensor_health import describe_faults
from skills.execution.control import ControlLoop, Result
from skills.execution.reports import Interruption
from skills.library import SkillDefinition
from skills.supervisor import HaltPolicy, NonePolicy, Policy, SupervisorConfig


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
            halting = decision.blind or self.supervisor.on_sensor_fault == "halt"
            if decision.sensor_faults and halting:
                return self._sensor_fault(loop, skill, progress, decision, q_ref)
            if not decision.unfamiliar:
                return None
            return self._unfamiliar(loop, skill, progress, decision, q_ref)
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

    def _unfamiliar(
        self,
        loop: ControlLoop,
        skill: SkillDefinition,
        progress: float,
        decision: Decision,
        q_ref: np.ndarray,
    ) -> Result:
        """React to an unfamiliar setup: with ``on_unfamiliar: halt`` and a policy that acts,
        a jerk-limited stop, then the end (``halted``, the unfamiliar parts in the reason);
        None when nothing is done (``continue``, the ``none`` policy, a branch gone open
        loop)."""
        if self.supervisor.on_unfamiliar != "halt":
            return None
        withheld = [u for u in decision.unfamiliarities if u.withheld]
        parts = withheld or list(decision.unfamiliarities)
        what = describe_all(parts)
        return self._halt(
            loop,
            skill,
            progress,
            decision,
            q_ref,
            parts[0].expert,
            f"halt on an unfamiliar setup: {what}",
            unfamiliar=what,
        )

    def _sensor_fault(
        self,
        loop: ControlLoop,
        skill: SkillDefinition,
        progress: float,
        decision: Decision,
        q_ref: np.ndarray,
    ) -> Result:
        """React to failing sensors the supervisor halts on (``on_sensor_fault: halt``, or
        none left that can judge): a jerk-limited stop, then the end (``halted``, the sensors
        in the reason)."""
        what = describe_faults(decision.sensor_faults)
        why = "no expert left that can judge" if decision.blind else "a failing sensor"
        return self._halt(
            loop,
            skill,
            progress,
            decision,
            q_ref,
            decision.sensor_faults[0].sensor,
            f"halt on {why}: {what}",
            sensor_fault=what,
        )

    def _halt(
        self,
        loop: ControlLoop,
        skill: SkillDefinition,
        progress: float,
        decision: Decision,
        q_ref: np.ndarray,
        who: str,
        reason: str,
        unfamiliar: str | None = None,
        sensor_fault: str | None = None,
    ) -> Result:
        """A jerk-limited stop and the end at rest, for a cause that a retry would meet again;
        None under the ``none`` policy or where the run goes on open loop."""
        if self.policy.name == "none" or self._branched():
            return None
        motion = HaltPolicy(self.supervisor).react(loop.robot, skill, loop.commander.setpoint)
        loop.tally.record_reaction(loop.robot.time(), who, unfamiliar, sensor_fault)
        result = loop.follow(motion, skill, progress, "reaction", q_ref)
        if result is not None:
            return result
        return loop.end_at_rest(skill, progress, "halted", reason, decision)

    def _branched(self) -> bool:
        """Whether the branch hook forked the run here (this branch then goes on open loop,
        under the ``none`` policy)."""
        if self.on_reaction is not None and self.on_reaction():
            self.policy = NonePolicy(self.supervisor)
            return True
        return False
