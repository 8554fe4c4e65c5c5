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

A retry either restarts the skill from its start or resumes it from the setpoint and phase it
was interrupted at (the skill's ``retry``). The start is the one its demonstrations share (the
DMP's learned start, object frame), not the pose the failed try began at: that pose, kept in
the frame of an object that was mislocated, lies off the demonstrated course relative to the
object found again (an overshoot's 7-10 cm, which the approach's GMR judges anomalous for the
whole wait). Both poses are mapped through the object's re-perceived pose, so a retry follows
a moved glass or box. The wait for the monitor's all-clear is where the skill's expectations
hold and the arm is safe, judged as an execution of the skill at the progress the retry starts
from:

* restart: move to the skill's start, then wait there (its expected course begins there; a
  wait at the retreat pose, which lies on no skill's course, is judged anomalous by a GMR
  that regresses the pose on progress, as the pouring approach's does);
* resume: move to the retreat pose in the object's frame as perceived again (above a glass
  that was slid away, not above the place it left), wait there, then move to the interrupted
  setpoint (the resumed pour starts from a tilted bottle, which would pour while it waited).
  The retreat pose lies off the skill's course by design, so the wait marks the pose-dependent
  feature groups off the course (``skills.features.POSE_DEPENDENT_GROUPS``, passed as
  ``Observation.off_course``): a GMR that regresses the pose on progress would call the whole
  wait anomalous (the pour's expects the bottle tilted over the glass at the interrupted
  progress), while the force on the tool and the camera's view keep their meaning there.

A monitor that never calls the scene normal ends the episode after ``settle_timeout``.

The DMP is integrated every ``skill_period`` (100 Hz by default: its Python integration costs
more than the whole controller); between updates the setpoint is extrapolated with the DMP's
twist, so the controller still gets a smooth setpoint every control step.

Reactions and holds start from the last *commanded* setpoint, not the measured pose: under
impedance control the measured pose is the setpoint plus the deflection ``K^-1 F_ext``, so
restarting from it would give way to a person's push by that deflection (and once more at
every restart).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from detectors.contracts import Decision, Observation
from skills.dmp import CartesianDMP
from skills.features import POSE_DEPENDENT_GROUPS, compute_features
from skills.library import SkillDefinition
from skills.motion import MoveTo
from skills.quaternion import (
    pose_compose,
    pose_in_frame,
    quat_conjugate,
    quat_error,
    quat_from_rotvec,
    quat_multiply,
    quat_rotate,
)
from skills.robot import Robot
from skills.supervisor import Motion, NonePolicy, Policy, SupervisorConfig, retreat_pose

Status = Literal["success", "halted", "aborted", "timeout", "diverged"]
# skill: a DMP runs; reaction: the supervisor's motion and hold; settle: the hold after the last
# skill; recovery: the move to a retry's start and the wait for the monitor's all-clear.
Phase = Literal["skill", "reaction", "settle", "recovery"]


class MonitorLike(Protocol):
    """What the executor needs of :class:`detectors.Monitor`."""

    def reset(self, skill: str) -> None: ...

    def step(self, observation: Observation) -> Decision: ...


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


@dataclass(frozen=True)
class Interruption:
    """A recovering policy's motion has ended: the skill is to be tried again."""

    decision: Decision
    t: float  # s, when the reaction started
    progress: float  # of the skill, when it was interrupted
    setpoint_in_object: tuple[np.ndarray, np.ndarray]  # the interrupted setpoint, object frame
    twist_in_object: np.ndarray  # its twist (6,) [v m/s, omega rad/s], object frame axes


PreTickHook = Callable[[str, float], None]
PostTickHook = Callable[[Tick], None]


def _rotate_twist(q: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """A twist (6,) [v, omega] expressed in axes turned by ``q`` (both halves rotated)."""
    return np.concatenate((quat_rotate(q, twist[:3]), quat_rotate(q, twist[3:])))


@dataclass
class ExecutorSettings:
    """Timing of the executor: a monitor tick every ``control_steps_per_tick`` control steps
    (``RatesConfig.control_steps_per_monitor``), a camera frame on the first tick at least
    ``camera_period`` s after the last one (None: no camera); the other periods in s."""

    control_steps_per_tick: int = 50  # 20 Hz at a 1 kHz control rate
    camera_period: float | None = 0.1
    skill_period: float = 0.01
    settle_time: float = 1.0
    time_limit: float | None = None  # s: end the episode as "timeout" once the clock reaches it
    hooks_pre: list[PreTickHook] = field(default_factory=list)
    hooks_post: list[PostTickHook] = field(default_factory=list)
    # Called when the policy is about to react; True means "go on open loop instead" (the run
    # was branched there: demo.twin forks the open-loop twin at this point).
    on_reaction: Callable[[], bool] | None = None
    # Locate the named object again before a retry (the world updates what object_pose
    # reports: e.g. a mislocated glass is found where it stands). None: poses stay as they are.
    reperceive: Callable[[str], None] | None = None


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
        self.policy = policy or NonePolicy(self.supervisor)
        self.settings = settings or ExecutorSettings()
        dt = robot.control_period
        self.steps_per_tick = int(self.settings.control_steps_per_tick)
        if self.steps_per_tick < 1 or self.steps_per_tick != self.settings.control_steps_per_tick:
            raise ValueError(
                "control_steps_per_tick must be a whole number >= 1, got "
                f"{self.settings.control_steps_per_tick}"
            )
        self.steps_per_skill_update = max(1, round(self.settings.skill_period / dt))
        self._tick_index = 0
        self._attempt = 0  # the running skill's try (0: the first)
        self._execution = 0  # monitored skill executions begun
        self._retries = 0  # retries made, over all skills
        self._first_reaction_t: float | None = None
        self._first_reaction_expert: str | None = None
        self._last_decision: Decision | None = None
        self._next_frame_t = 0.0
        self._steps = 0
        self._setpoint: dict[str, np.ndarray] | None = None  # the last command, base frame
        self._off_course: tuple[str, ...] = ()  # feature groups held off the course (a wait)
        # Per skill, the wrist force when its current try began at progress 0 (N, base frame):
        # force_change's reference, kept when a try resumes mid-skill.
        self._force_at_start: dict[str, np.ndarray] = {}

    def _command(self, p: np.ndarray, q: np.ndarray, v=None, w=None) -> None:
        """Send a setpoint (pose, twist) to the robot and remember it."""
        v = np.zeros(3) if v is None else v
        w = np.zeros(3) if w is None else w
        self._setpoint = {
            "position": p,
            "quaternion": q,
            "linear_velocity": v,
            "angular_velocity": w,
        }
        self.robot.command(p, q, np.concatenate((v, w)))

    # ------------------------------------------------------------------------------ running
    def run(self) -> Outcome:
        """Execute every skill (with its retries), then settle; return how the episode ended."""
        for skill in self.skills:
            outcome = self._run_with_retries(skill)
            if outcome is not None:
                return outcome
        last = self.skills[-1]
        outcome = self._hold(last, 1.0, self.settings.settle_time, "settle")
        if isinstance(outcome, Interruption):  # recover, after the last skill: nothing to retry
            return self._end_at_rest(
                last,
                1.0,
                "halted",
                f"{self.policy.name} on an anomaly flagged by {outcome.decision.expert} after "
                "the last skill (nothing left to retry)",
                outcome.decision,
            )
        if outcome is not None:
            return outcome
        return self._outcome("success", "all skills finished", last.id)

    def _outcome(self, status: Status, reason: str, skill: str, **kw) -> Outcome:
        """An episode's end, with what every outcome carries: the time, the first reaction's
        time and the retries made."""
        return Outcome(
            status,
            reason,
            skill,
            kw.pop("t", self.robot.time()),
            reaction_t=self._first_reaction_t,
            retries=self._retries,
            reaction_expert=self._first_reaction_expert,
            **kw,
        )

    def _run_with_retries(self, skill: SkillDefinition) -> Outcome | None:
        """Run ``skill``; under a recovering policy, try it again after each interruption.

        Returns the outcome that ends the episode, or None when the skill finished.
        """
        self._attempt = 0
        progress = 0.0
        while True:
            result = self._run_skill(skill, progress)
            if not isinstance(result, Interruption):
                return result
            tries = self._attempt + 1
            if self._attempt >= self.supervisor.max_retries:
                return self._end_at_rest(
                    skill,
                    result.progress,
                    "aborted",
                    f"the anomaly ({result.decision.expert}) came back on try {tries} of "
                    f"{self.supervisor.max_retries + 1}",
                    result.decision,
                )
            self._attempt += 1
            self._retries += 1
            if self.settings.reperceive is not None:
                self.settings.reperceive(skill.object)
            resume = skill.retry == "resume"
            progress = result.progress if resume else 0.0
            start = result.setpoint_in_object if resume else self._learned_start(skill)
            target = pose_compose(*self._object(skill), *start)
            # Wait where the skill's expectations hold and the arm is safe: a restart at the
            # skill's start (it begins there); a resume at the retreat pose, since its own
            # start is mid-task (a tilted bottle would pour while it waited). The retreat was
            # planned in the object's frame as perceived before; the wait is at the retreat
            # pose in the frame perceived now (above a glass a person slid away, not above
            # the place it left, which the GMR would judge off course in the glass's frame).
            if resume:
                # Back on the course in motion: the interrupted setpoint is reached at its twist
                # (mapped like the pose), and the DMP goes on from that state, so the resumed
                # skill keeps the demonstrations' timing (from rest it would lag their course:
                # the pour descends 15 cm/s early on).
                twist = _rotate_twist(self._object(skill)[1], result.twist_in_object)
                safe = retreat_pose(self.robot, skill)
                outcome = (
                    (self._move_to(skill, progress, safe) if safe is not None else None)
                    or self._settle(skill, progress, off_course=POSE_DEPENDENT_GROUPS)
                    or self._move_to(skill, progress, target, twist)
                )
            else:
                outcome = self._move_to(skill, progress, target) or self._settle(skill, progress)
            if outcome is not None:
                return outcome

    def _object(self, skill: SkillDefinition) -> tuple[np.ndarray, np.ndarray]:
        return self.robot.object_pose(skill.object)

    def _learned_start(self, skill: SkillDefinition) -> tuple[np.ndarray, np.ndarray]:
        """Where a restart begins: the mean start of the skill's demonstrations, in its object
        frame (position m, quaternion xyzw), which is where its expected course begins."""
        dmp = self.dmps[skill.id]
        return dmp.start_position_.copy(), dmp.start_quaternion_.copy()

    def _run_skill(
        self, skill: SkillDefinition, progress: float = 0.0
    ) -> Outcome | Interruption | None:
        """One try of ``skill``, from its start or (``progress`` > 0) resumed at that phase."""
        robot, dmp = self.robot, self.dmps[skill.id]
        robot.set_gains(np.asarray(skill.stiffness))
        self._reset_monitor(skill)
        if progress == 0.0:
            self._force_at_start.pop(skill.id, None)  # the try's first tick sets it
        start, start_twist = robot.tcp_pose(), None
        if self._setpoint is not None and progress > 0.0:
            # A resume goes on from the setpoint (and its twist) the recovery left it at.
            start = self._setpoint["position"], self._setpoint["quaternion"]
            start_twist = np.concatenate(
                (self._setpoint["linear_velocity"], self._setpoint["angular_velocity"])
            )
        object_pose = self._object(skill)
        dmp.reset(
            start_pose=start, object_pose=object_pose, start_twist=start_twist, progress=progress
        )
        q_ref = skill.keyframes[0].quaternion()
        timeout = skill.timeout_factor * dmp.tau
        t0 = robot.time()
        p_d, q_d = start
        v_d, w_d = np.zeros(3), np.zeros(3)
        since_update = self.steps_per_skill_update  # update on the first step
        dt_update = self.steps_per_skill_update * robot.control_period
        while True:
            if since_update >= self.steps_per_skill_update:
                p, q = robot.tcp_pose()
                error = np.concatenate((p_d - p, quat_error(q_d, q)))
                p_d, q_d, v_d, w_d, _ = dmp.step(dt_update, tracking_error=error)
                since_update = 0
            # Extrapolate between DMP updates with its twist (first order).
            lead = since_update * robot.control_period
            q_cmd = quat_multiply(quat_from_rotvec(w_d * lead), q_d) if lead else q_d
            self._command(p_d + v_d * lead, q_cmd, v_d, w_d)
            since_update += 1
            outcome = self._advance(skill, dmp.progress, "skill", q_ref)
            if outcome is not None:
                return outcome
            if dmp.done and since_update >= self.steps_per_skill_update:
                return None
            if robot.time() - t0 > timeout:
                return self._outcome(
                    "timeout", f"skill {skill.id!r} did not converge in {timeout:.1f} s", skill.id
                )

    def _reset_monitor(self, skill: SkillDefinition) -> None:
        """Start a new monitored execution of ``skill`` (the filter and expert state reset)."""
        if self.monitor is not None:
            self.monitor.reset(skill.id)
        self._execution += 1

    def _hold(
        self, skill: SkillDefinition, progress: float, duration: float, phase: Phase
    ) -> Outcome | None:
        """Hold the last commanded pose (at rest) for ``duration`` s, ticking the monitor."""
        robot = self.robot
        q_ref = skill.keyframes[0].quaternion()
        if self._setpoint is None:
            p, q = robot.tcp_pose()
        else:
            p, q = self._setpoint["position"], self._setpoint["quaternion"]
        self._command(p, q)
        for _ in range(round(duration / robot.control_period)):
            outcome = self._advance(skill, progress, phase, q_ref)
            if outcome is not None:
                return outcome
        return None

    def _move_to(
        self,
        skill: SkillDefinition,
        progress: float,
        target: tuple[np.ndarray, np.ndarray],
        twist: np.ndarray | None = None,
    ) -> Outcome | None:
        """A jerk-limited motion from the last setpoint (a reaction has set one) to ``target``
        (base frame), arriving at rest or at ``twist`` (6,), ticking the monitor in the
        recovery phase; None when it arrived."""
        motion = MoveTo(
            **self._setpoint,
            target_position=target[0],
            target_quaternion=target[1],
            limits=self.supervisor.limits,
            dt=self.robot.control_period,
            target_linear_velocity=None if twist is None else twist[:3],
            target_angular_velocity=None if twist is None else twist[3:],
        )
        return self._follow(motion, skill, progress, "recovery", skill.keyframes[0].quaternion())

    def _follow(
        self,
        motion: Motion,
        skill: SkillDefinition,
        progress: float,
        phase: Phase,
        q_ref: np.ndarray,
    ) -> Outcome | Interruption | None:
        """Command ``motion`` step by step until it has finished, ticking the monitor in
        ``phase``; None when it has, else what ended it (only divergence or the time limit:
        no reaction starts outside the skill and settle phases)."""
        finished = False
        while not finished:
            p, q, v, w, finished = motion.step()
            self._command(p, q, v, w)
            outcome = self._advance(skill, progress, phase, q_ref)
            if outcome is not None:
                return outcome
        return None

    def _settle(
        self, skill: SkillDefinition, progress: float, off_course: tuple[str, ...] = ()
    ) -> Outcome | None:
        """Hold the present setpoint until the monitor has judged the scene normal for
        ``settle_time`` s without a break, as a new execution of ``skill`` at ``progress``,
        with the feature groups ``off_course`` not judged against the course (the held pose
        is not on it).

        Returns None when it has, else the outcome that ends the episode (``aborted`` after
        ``settle_timeout`` s).
        """
        self._off_course = off_course
        try:
            return self._wait_for_calm(skill, progress)
        finally:
            self._off_course = ()

    def _wait_for_calm(self, skill: SkillDefinition, progress: float) -> Outcome | None:
        robot, sup = self.robot, self.supervisor
        self._reset_monitor(skill)
        q_ref = skill.keyframes[0].quaternion()
        self._command(self._setpoint["position"], self._setpoint["quaternion"])
        t_end = robot.time() + sup.settle_timeout
        calm_since = robot.time()
        ticks = self._tick_index
        while robot.time() < t_end - 1e-9:
            outcome = self._advance(skill, progress, "recovery", q_ref)
            if outcome is not None:
                return outcome
            if self._tick_index == ticks:
                continue  # no tick this step: no new judgement
            ticks = self._tick_index
            decision = self._last_decision
            if decision is not None and decision.anomaly:
                calm_since = robot.time()
            elif robot.time() - calm_since >= sup.settle_time - 1e-9:
                return None
        return self._end_at_rest(
            skill,
            progress,
            "aborted",
            f"the scene was not judged normal for {sup.settle_time:g} s within "
            f"{sup.settle_timeout:g} s",
            self._last_decision,
        )

    def _end_at_rest(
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
        outcome = self._hold(skill, progress, self.supervisor.hold_time, "reaction")
        if outcome is not None:
            return outcome
        return self._outcome(status, reason, skill.id, decision=decision)

    def _tick(
        self, skill: SkillDefinition, progress: float, phase: Phase, q_ref: np.ndarray
    ) -> Outcome | Interruption | None:
        robot, settings = self.robot, self.settings
        t = robot.time()
        for hook in settings.hooks_pre:
            hook(skill.id, progress)
        frame = None
        if settings.camera_period is not None and t + 1e-9 >= self._next_frame_t:
            frame = robot.render()
            self._next_frame_t = t + settings.camera_period
        observation = Observation(
            t=t,
            skill=skill.id,
            description=skill.description,
            progress=float(progress),
            features=self._features(skill, q_ref, progress),
            frame=frame,
            off_course=self._off_course,
        )
        decision = self.monitor.step(observation) if self.monitor is not None else None
        self._last_decision = decision
        tick = Tick(
            self._tick_index,
            t,
            skill.id,
            float(progress),
            phase,
            observation,
            decision,
            self._attempt,
            self._execution,
        )
        self._tick_index += 1
        for hook in settings.hooks_post:
            hook(tick)
        if phase == "skill" or phase == "settle":
            if decision is not None and decision.anomaly:
                motion = self.policy.react(robot, skill, self._setpoint)
                if motion is not None:
                    if settings.on_reaction is not None and settings.on_reaction():
                        self.policy = NonePolicy(self.supervisor)  # this branch: open loop
                        return None
                    return self._react(skill, progress, motion, decision, q_ref)
        return None

    def _features(
        self, skill: SkillDefinition, q_ref: np.ndarray, progress: float
    ) -> dict[str, np.ndarray]:
        """The tick's feature groups; the first tick of a try from the skill's start sets the
        reference of ``force_change`` (the sensor is read on ticks only, so the reference is
        a reading like every other)."""
        start = self._force_at_start.get(skill.id)
        features = compute_features(self.robot, skill.features_frame, q_ref, progress, start)
        if start is None:
            self._force_at_start[skill.id] = features["force"].copy()
        return features

    def _react(
        self,
        skill: SkillDefinition,
        progress: float,
        motion: Motion,
        decision: Decision,
        q_ref: np.ndarray,
    ) -> Outcome | Interruption:
        robot = self.robot
        t_react = robot.time()
        if self._first_reaction_t is None:
            self._first_reaction_t, self._first_reaction_expert = t_react, decision.expert
        object_pose = self._object(skill)
        interrupted = pose_in_frame(
            self._setpoint["position"], self._setpoint["quaternion"], *object_pose
        )
        interrupted_twist = _rotate_twist(
            quat_conjugate(object_pose[1]),
            np.concatenate((self._setpoint["linear_velocity"], self._setpoint["angular_velocity"])),
        )
        outcome = self._follow(motion, skill, progress, "reaction", q_ref)
        if outcome is not None:
            return outcome
        if self.policy.recovers:
            return Interruption(decision, t_react, progress, interrupted, interrupted_twist)
        return self._end_at_rest(
            skill,
            progress,
            "halted",
            f"{self.policy.name} on an anomaly flagged by {decision.expert}",
            decision,
        )

    def _advance(
        self, skill: SkillDefinition, progress: float, phase: Phase, q_ref: np.ndarray
    ) -> Outcome | Interruption | None:
        """One control step under the present setpoint, then a monitor tick when one is due.

        Returns the outcome that ends the episode (diverged, or a reaction's end), or the
        interruption of a recovering policy's reaction, else None.
        """
        self.robot.step()
        self._steps += 1
        diverged = self._check_finite(skill)
        if diverged is not None:
            return diverged
        if self._steps % self.steps_per_tick == 0:
            outcome = self._tick(skill, progress, phase, q_ref)
            if outcome is not None:
                return outcome
        limit = self.settings.time_limit  # after the tick: a tick at the limit is still made
        if limit is not None and self.robot.time() >= limit - 1e-9:
            return self._outcome("timeout", f"episode time limit {limit:g} s", skill.id, t=limit)
        return None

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
            return self._outcome("diverged", "non-finite or runaway TCP state", skill.id)
        return None
