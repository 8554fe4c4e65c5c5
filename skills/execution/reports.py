"""What an execution reports: a :class:`Tick` per monitor tick, an :class:`Outcome` per
episode, an :class:`Interruption` when a recovering reaction has ended, and the
:class:`EpisodeTally` every outcome carries."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from detectors.contracts import Decision, Observation

Status = Literal["success", "halted", "aborted", "timeout", "diverged", "reflex"]
# skill: a DMP runs; reaction: the supervisor's motion and hold; settle: the hold after the last
# skill; recovery: the move to a retry's start and the wait for the monitor's all-clear.
Phase = Literal["skill", "reaction", "settle", "recovery"]


@dataclass(frozen=True)
class Tick:
    """One monitor tick, as hooks see it."""

    index: int
    t: float
    skill: str
    progress: float
    phase: Phase
    observation: Observation
    decision: Decision | None
    attempt: int = 0  # the running skill's try: 0 the first, k its k-th retry
    execution: int = 0  # monitored skill executions so far (a monitor reset starts one)


@dataclass(frozen=True)
class Outcome:
    """Why an episode ended."""

    status: Status
    reason: str
    skill: str
    t: float
    decision: Decision | None = None
    reaction_t: float | None = None  # s, when the supervisor first started acting
    retries: int = 0  # retries the recover policy made, over all skills
    reaction_expert: str | None = None  # the expert that decided the first reaction
    # The first reaction's unfamiliar parts (detectors.competence.describe_all) when it was a
    # stop on an unfamiliar setup, not on an anomaly; None otherwise.
    unfamiliar: str | None = None
    # The failing sensors (detectors.sensor_health.describe_faults) when the first reaction
    # was a stop on failing sensors; None otherwise.
    sensor_fault: str | None = None


@dataclass(frozen=True)
class Interruption:
    """A recovering policy's motion has ended: the skill is to be tried again."""

    decision: Decision
    t: float  # s, when the reaction started
    progress: float  # of the skill, when it was interrupted
    setpoint_in_object: tuple[np.ndarray, np.ndarray]  # the interrupted setpoint, object frame
    twist_in_object: np.ndarray  # its twist (6,) [v m/s, omega rad/s], object frame axes


@dataclass
class EpisodeTally:
    """What every outcome of an episode carries: its first reaction and its retries.

    Attributes:
        reaction_t: s, when the supervisor first started acting; None before.
        reaction_expert: The expert that decided that reaction.
        retries: Retries the recover policy made, over all skills.
        unfamiliar: What was unfamiliar when that reaction was a stop on an unfamiliar setup.
        sensor_fault: The failing sensors when that reaction was a stop on them.
    """

    reaction_t: float | None = None
    reaction_expert: str | None = None
    retries: int = 0
    unfamiliar: str | None = None
    sensor_fault: str | None = None

    def record_reaction(
        self,
        t: float,
        expert: str,
        unfamiliar: str | None = None,
        sensor_fault: str | None = None,
    ) -> None:
        """Note a reaction that starts at ``t`` s (``unfamiliar``: the parts, for a stop on an
        unfamiliar setup; ``sensor_fault``: the sensors, for a stop on failing sensors); only
        the episode's first one is kept."""
        if self.reaction_t is None:
            self.reaction_t, self.reaction_expert = t, expert
            self.unfamiliar, self.sensor_fault = unfamiliar, sensor_fault

    def outcome(
        self, status: Status, reason: str, skill: str, t: float, decision: Decision | None = None
    ) -> Outcome:
        """The episode's end at ``t`` s, with the tally."""
        return Outcome(
            status,
            reason,
            skill,
            t,
            decision=decision,
            reaction_t=self.reaction_t,
            retries=self.retries,
            reaction_expert=self.reaction_expert,
            unfamiliar=self.unfamiliar,
            sensor_fault=self.sensor_fault,
        )
