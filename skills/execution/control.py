"""The control loop: one control step at a time under the present setpoint, ticks when due.

Every control step: ``robot.step``, then a check that the TCP state is finite and near the
robot (else the episode ends ``diverged``) and that no reflex stopped the arm (a joint past
its limits, :mod:`robots.reflexes`: the episode ends ``reflex``), then the monitor tick when
one is due, then the episode's time limit (after the tick: a tick at the limit is still
made). A tick in the skill or settle phase whose decision is an anomaly is handed to the
:class:`AnomalyResponse` (the supervisor's reaction), which runs its motion through this same
loop; so is one whose decision is a confirmed unfamiliar setup or names a failing sensor.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from detectors.contracts import Decision
from skills.execution.reports import EpisodeTally, Interruption, Outcome, Phase, Status
from skills.execution.setpoint import SetpointCommander
from skills.execution.ticker import MonitorTicker
from skills.library import SkillDefinition
from skills.robot import Robot
from skills.supervisor import Motion

# What a step of the loop can end in: the episode's outcome, a recovering reaction's end.
Result = Outcome | Interruption | None

# Phases in which an anomaly starts a reaction: the other phases are the reaction itself and
# the recovery, whose motions are the supervisor's own.
REACTING_PHASES = ("skill", "settle")


class AnomalyResponse(Protocol):
    """What the loop calls on an anomaly, or a confirmed unfamiliar setup, in a reacting
    phase: the supervisor's reaction (:class:`~skills.execution.reaction.Reactor`)."""

    def __call__(
        self,
        loop: ControlLoop,
        skill: SkillDefinition,
        progress: float,
        decision: Decision,
        q_ref: np.ndarray,
    ) -> Result: ...


class ControlLoop:
    """Steps the robot, ticks the monitor, and runs motions and holds on the setpoint.

    Args:
        robot: The robot.
        commander: Sends and remembers the setpoints.
        ticker: The monitor's ticks.
        respond: The response to an anomaly in the skill or settle phase.
        hold_time: s the arm holds at rest before an episode ends after a reaction.
        time_limit: s on the robot's clock at which the episode ends as ``timeout``; None: none.

    Attributes:
        tally: The episode's first reaction and retries, carried by every outcome.
    """

    def __init__(
        self,
        robot: Robot,
        commander: SetpointCommander,
        ticker: MonitorTicker,
        respond: AnomalyResponse,
        hold_time: float,
        time_limit: float | None,
    ) -> None:
        self.robot = robot
        self.commander = commander
        self.ticker = ticker
        self.respond = respond
        self.hold_time = hold_time
        self.time_limit = time_limit
        self.tally = EpisodeTally()
        # A robot with reflexes says which stopped it (robots.reflexes); others have none.
        self._reflex = getattr(robot, "reflex", None)

    def outcome(self, status: Status, reason: str, skill: str, **kw) -> Outcome:
        """An episode's end now (or at ``t``), with the tally."""
        return self.tally.outcome(status, reason, skill, kw.pop("t", self.robot.time()), **kw)

    def advance(
        self, skill: SkillDefinition, progress: float, phase: Phase, q_ref: np.ndarray
    ) -> Result:
        """One control step under the present setpoint, then a monitor tick when one is due.

        Returns the outcome that ends the episode (diverged, or a reaction's end), or the
        interruption of a recovering policy's reaction, else None.
        """
        self.robot.step()
        due = self.ticker.count_step()
        diverged = self._check_finite(skill)
        if diverged is not None:
            return diverged
        reflex = self._reflex() if self._reflex is not None else None
        if reflex is not None:
            return self.outcome("reflex", f"reflex: {reflex.describe()}", skill.id, t=reflex.t)
        if due:
            decision = self.ticker.tick(skill, progress, phase, q_ref).decision
            acting = decision is not None and (decision.state != "normal" or decision.blind)
            if phase in REACTING_PHASES and acting:
                result = self.respond(self, skill, progress, decision, q_ref)
                if result is not None:
                    return result
        limit = self.time_limit
        if limit is not None and self.robot.time() >= limit - 1e-9:
            return self.outcome("timeout", f"episode time limit {limit:g} s", skill.id, t=limit)
        return None

    def follow(
        self,
        motion: Motion,
        skill: SkillDefinition,
        progress: float,
        phase: Phase,
        q_ref: np.ndarray,
    ) -> Result:
        """Command ``motion`` step by step until it has finished, ticking the monitor in
        ``phase``; None when it has, else what ended it (only divergence or the time limit:
        no reaction starts outside the skill and settle phases)."""
        finished = False
        while not finished:
            p, q, v, w, finished = motion.step()
            self.commander.command(p, q, v, w)
            result = self.advance(skill, progress, phase, q_ref)
            if result is not None:
                return result
        return None

    def hold(
        self, skill: SkillDefinition, progress: float, duration: float, phase: Phase
    ) -> Result:
        """Hold the last commanded pose (at rest) for ``duration`` s, ticking the monitor."""
        q_ref = skill.keyframes[0].quaternion()
        self.commander.hold()
        for _ in range(round(duration / self.robot.control_period)):
            result = self.advance(skill, progress, phase, q_ref)
            if result is not None:
                return result
        return None

    def end_at_rest(
        self,
        skill: SkillDefinition,
        progress: float,
        status: Status,
        reason: str,
        decision: Decision | None,
    ) -> Outcome:
        """End the episode with ``status`` after the arm has held where the supervisor left it
        (the retreat pose after a reaction, the wait's pose after a timeout), at rest, for
        ``hold_time`` s."""
        result = self.hold(skill, progress, self.hold_time, "reaction")
        if result is not None:
            return result
        return self.outcome(status, reason, skill.id, decision=decision)

    def _check_finite(self, skill: SkillDefinition) -> Outcome | None:
        p, q = self.robot.tcp_pose()
        # Every control step: floats, not four numpy reductions on a 3- and a 4-vector.
        # A NaN position fails ``abs(x) <= 10`` as it failed ``max(|p|) > 10``'s finiteness test.
        px, py, pz = p.tolist()
        qx, qy, qz, qw = q.tolist()
        if not (
            abs(px) <= 10.0
            and abs(py) <= 10.0
            and abs(pz) <= 10.0
            and math.isfinite(qx)
            and math.isfinite(qy)
            and math.isfinite(qz)
            and math.isfinite(qw)
        ):
            return self.outcome("diverged", "non-finite or runaway TCP state", skill.id)
        return None
