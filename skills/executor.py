"""The task executor: runs skills on a robot with the monitor in the loop.

Order of work (fixed):

    every control step   DMP setpoint -> robot.command -> robot.step
    every monitor tick   pre-tick hooks (the world: timed anomalies) -> features, frame if the
                         camera is due -> monitor.step -> post-tick hooks (recorders)
                         -> supervisor, if the decision is an anomaly
    on a reaction        the supervisor's motion replaces the DMP; ticks go on; after the motion
                         and ``hold_time`` the episode ends as ``halted``
    with ``recover``     after the motion: re-perceive the skill's object, wait until the
                         monitor judges the scene normal for ``settle_time``, run the skill
                         again (a new monitored execution); an anomaly on the last of
                         ``max_retries`` retries ends the episode ``aborted`` at the retreat
                         pose

A monitor that never calls the scene normal ends the episode after ``settle_timeout``. After
the last skill the arm holds its setpoint for ``ExecutorSettings.settle_time`` s, still
monitored (the settle phase, in which an anomaly still starts a reaction).

:class:`TaskExecutor` composes the parts of :mod:`skills.execution`, one job each: the DMP
skill advanced under the controller (:mod:`~skills.execution.stepper`; why the DMP runs at
``skill_period`` and is extrapolated between updates), the monitor's ticks and camera frames
(:mod:`~skills.execution.ticker`), the control loop (:mod:`~skills.execution.control`), the
reaction (:mod:`~skills.execution.reaction`), the retry loop (:mod:`~skills.execution.recovery`;
where a retry starts and waits, and why) and the last commanded setpoint every motion starts
from (:mod:`~skills.execution.setpoint`; why not the measured pose).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from skills.dmp import CartesianDMP
from skills.execution.control import ControlLoop
from skills.execution.reaction import Reactor
from skills.execution.recovery import RecoveryLoop
from skills.execution.reports import Interruption, Outcome, Phase, Status, Tick
from skills.execution.setpoint import SetpointCommander
from skills.execution.settings import ExecutorSettings, PostTickHook, PreTickHook
from skills.execution.stepper import SkillStepper
from skills.execution.ticker import MonitorLike, MonitorTicker
from skills.library import SkillDefinition
from skills.robot import Robot
from skills.supervisor import NonePolicy, Policy, SupervisorConfig

__all__ = [
    "ExecutorSettings",
    "Interruption",
    "MonitorLike",
    "Outcome",
    "Phase",
    "PostTickHook",
    "PreTickHook",
    "Status",
    "TaskExecutor",
    "Tick",
]


class TaskExecutor:
    """Runs a sequence of DMP skills under impedance control, monitored every tick.

    Args:
        robot: Anything that follows :class:`skills.robot.Robot`.
        skills: Skill definitions, in execution order.
        dmps: A fitted DMP per skill id (learned in the skill's object frame).
        monitor: The anomaly monitor, or None to run unmonitored.
        policy: The supervisor policy (``none`` if None).
        supervisor: Its settings (``hold_time``).
        settings: Rates, settle time and hooks.
    """

    def __init__(
        self,
        robot: Robot,
        skills: Sequence[SkillDefinition],
        dmps: Mapping[str, CartesianDMP],
        monitor: MonitorLike | None = None,
        policy: Policy | None = None,
        supervisor: SupervisorConfig | None = None,
        settings: ExecutorSettings | None = None,
    ):
        missing = [s.id for s in skills if s.id not in dmps]
        if missing:
            raise ValueError(f"no DMP for skills {missing}; train them first")
        self.robot = robot
        self.skills = list(skills)
        self.dmps = dmps
        self.monitor = monitor
        self.supervisor = supervisor or SupervisorConfig()
        self.settings = settings or ExecutorSettings()
        ticker = MonitorTicker(robot, monitor, self.settings)
        self.steps_per_tick = ticker.steps_per_tick
        self.steps_per_skill_update = max(
            1, round(self.settings.skill_period / robot.control_period)
        )
        self._reactor = Reactor(
            policy or NonePolicy(self.supervisor), self.supervisor, self.settings.on_reaction
        )
        self._loop = ControlLoop(
            robot,
            SetpointCommander(robot),
            ticker,
            self._reactor,
            self.supervisor.hold_time,
            self.settings.time_limit,
        )
        stepper = SkillStepper(self._loop, dmps, self.steps_per_skill_update)
        self._recovery = RecoveryLoop(
            self._loop, stepper, dmps, self.supervisor, self.settings.reperceive
        )

    @property
    def policy(self) -> Policy:
        """The supervisor policy in force (``none`` once a branch went on open loop)."""
        return self._reactor.policy

    @policy.setter
    def policy(self, policy: Policy) -> None:
        self._reactor.policy = policy

    def run(self) -> Outcome:
        """Execute every skill (with its retries), then settle; return how the episode ended."""
        for skill in self.skills:
            outcome = self._recovery.run(skill)
            if outcome is not None:
                return outcome
        last = self.skills[-1]
        result = self._loop.hold(last, 1.0, self.settings.settle_time, "settle")
        if isinstance(result, Interruption):  # recover, after the last skill: nothing to retry
            return self._loop.end_at_rest(
                last,
                1.0,
                "halted",
                f"{self.policy.name} on an anomaly flagged by {result.decision.expert} after "
                "the last skill (nothing left to retry)",
                result.decision,
            )
        if result is not None:
            return result
        return self._loop.outcome("success", "all skills finished", last.id)
