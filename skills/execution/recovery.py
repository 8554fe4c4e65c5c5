"""The recover policy's retry loop: re-perceive, wait for the all-clear, try the skill again.

After a recovering reaction's motion: re-perceive the skill's object, wait until the monitor
judges the scene normal for ``settle_time``, run the skill again (a new monitored execution);
an anomaly on the last of ``max_retries`` retries ends the episode ``aborted`` at the retreat
pose, and so does a monitor that never calls the scene normal within ``settle_timeout``.

A retry either restarts the skill from its start or resumes it from the setpoint and phase it
was interrupted at (the skill's ``retry``); a skill interrupted after its phase had ended
(progress 1, the arm still converging to its goal) resumes at the end of the phase, where
nothing is left of its course but that convergence, which the DMP's attractor alone makes.
The start is the one its demonstrations share (the DMP's learned start, object frame), not
the pose the failed try began at: that pose, kept in the frame of an object that was
mislocated, lies off the demonstrated course relative to the object found again (an
overshoot's 7-10 cm, which the approach's GMR judges anomalous for the whole wait). Both
poses are mapped through the object's re-perceived pose, so a retry follows a moved glass or
box. The wait for the monitor's all-clear is where the skill's expectations hold and the arm is
safe, judged as an execution of the skill at the progress the retry starts from:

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
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from skills.dmp import CartesianDMP
from skills.execution.control import ControlLoop, Result
from skills.execution.reports import Interruption, Outcome
from skills.execution.setpoint import Pose, rotate_twist
from skills.execution.stepper import SkillStepper
from skills.features import POSE_DEPENDENT_GROUPS
from skills.library import SkillDefinition
from skills.motion import MotionState, MotionTarget, MoveTo
from skills.quaternion import pose_compose
from skills.supervisor import SupervisorConfig, retreat_pose


class RecoveryLoop:
    """Runs a skill and, under a recovering policy, tries it again after each interruption.

    Args:
        loop: The control loop (robot, setpoints, ticks, tally).
        stepper: Runs one try of a skill.
        dmps: A fitted DMP per skill id (a restart's learned start).
        supervisor: ``max_retries``, ``settle_time``, ``settle_timeout`` and the motion limits.
        reperceive: Locates the named object again before a retry; None: poses stay.
    """

    def __init__(
        self,
        loop: ControlLoop,
        stepper: SkillStepper,
        dmps: Mapping[str, CartesianDMP],
        supervisor: SupervisorConfig,
        reperceive: Callable[[str], None] | None,
    ) -> None:
        self.loop = loop
        self.stepper = stepper
        self.dmps = dmps
        self.supervisor = supervisor
        self.reperceive = reperceive

    def run(self, skill: SkillDefinition) -> Outcome | None:
        """Run ``skill`` with its retries; the outcome that ends the episode, or None when the
        skill finished."""
        ticker = self.loop.ticker
        ticker.attempt = 0
        progress = 0.0
        while True:
            result = self.stepper.run(skill, progress)
            if not isinstance(result, Interruption):
                return result
            tries = ticker.attempt + 1
            if ticker.attempt >= self.supervisor.max_retries:
                return self.loop.end_at_rest(
                    skill,
                    result.progress,
                    "aborted",
                    f"the anomaly ({result.decision.expert}) came back on try {tries} of "
                    f"{self.supervisor.max_retries + 1}",
                    result.decision,
                )
            ticker.attempt += 1
            self.loop.tally.retries += 1
            if self.reperceive is not None:
                self.reperceive(skill.object)
            # a resume at progress 1 goes on at the phase's end: the goal's attractor alone
            progress = result.progress if skill.retry == "resume" else 0.0
            outcome = self._return_to_course(skill, result, progress)
            if outcome is not None:
                return outcome

    def _return_to_course(
        self, skill: SkillDefinition, result: Interruption, progress: float
    ) -> Result:
        """Move to where the retry starts and wait there (restart) or on the way (resume) for
        the monitor's all-clear (see the module docstring); None when the retry may begin."""
        robot = self.loop.robot
        resume = skill.retry == "resume"
        start = result.setpoint_in_object if resume else self._learned_start(skill)
        frame = robot.object_pose(skill.object)
        target = pose_compose(*frame, *start)
        if not resume:
            return self._move_to(skill, progress, target) or self.settle(skill, progress)
        # Back on the course in motion: the interrupted setpoint is reached at its twist
        # (mapped like the pose), and the DMP goes on from that state, so the resumed skill
        # keeps the demonstrations' timing (from rest it would lag their course: the pour
        # descends 15 cm/s early on). The retreat was planned in the object's frame as
        # perceived before; the wait is at the retreat pose in the frame perceived now.
        twist = rotate_twist(frame[1], result.twist_in_object)
        safe = retreat_pose(robot, skill)
        return (
            (self._move_to(skill, progress, safe) if safe is not None else None)
            or self.settle(skill, progress, off_course=POSE_DEPENDENT_GROUPS)
            or self._move_to(skill, progress, target, twist)
        )

    def _learned_start(self, skill: SkillDefinition) -> Pose:
        """Where a restart begins: the mean start of the skill's demonstrations, in its object
        frame (position m, quaternion xyzw), which is where its expected course begins."""
        dmp = self.dmps[skill.id]
        return dmp.start_position_.copy(), dmp.start_quaternion_.copy()

    def _move_to(
        self,
        skill: SkillDefinition,
        progress: float,
        target: Pose,
        twist: np.ndarray | None = None,
    ) -> Result:
        """A jerk-limited motion from the last setpoint (a reaction has set one) to ``target``
        (base frame), arriving at rest or at ``twist`` (6,), ticking the monitor in the
        recovery phase; None when it arrived."""
        motion = MoveTo(
            MotionState(**self.loop.commander.setpoint),
            MotionTarget(
                target[0],
                target[1],
                None if twist is None else twist[:3],
                None if twist is None else twist[3:],
            ),
            limits=self.supervisor.limits,
            dt=self.loop.robot.control_period,
        )
        q_ref = skill.keyframes[0].quaternion()
        return self.loop.follow(motion, skill, progress, "recovery", q_ref)

    def settle(
        self, skill: SkillDefinition, progress: float, off_course: tuple[str, ...] = ()
    ) -> Result:
        """Hold the present setpoint until the monitor has judged the scene normal for
        ``settle_time`` s without a break, as a new execution of ``skill`` at ``progress``,
        with the feature groups ``off_course`` not judged against the course (the held pose
        is not on it).

        Returns None when it has, else the outcome that ends the episode (``aborted`` after
        ``settle_timeout`` s).
        """
        with self.loop.ticker.holding_off_course(off_course):
            return self._wait_for_calm(skill, progress)

    def _wait_for_calm(self, skill: SkillDefinition, progress: float) -> Result:
        loop, sup = self.loop, self.supervisor
        robot, ticker = loop.robot, loop.ticker
        ticker.begin_execution(skill)
        q_ref = skill.keyframes[0].quaternion()
        loop.commander.command(*loop.commander.pose())
        t_end = robot.time() + sup.settle_timeout
        calm_since = robot.time()
        ticks = ticker.index
        while robot.time() < t_end - 1e-9:
            result = loop.advance(skill, progress, "recovery", q_ref)
            if result is not None:
                return result
            if ticker.index == ticks:
                continue  # no tick this step: no new judgement
            ticks = ticker.index
            decision = ticker.last_decision
            if decision is not None and decision.anomaly:
                calm_since = robot.time()
            elif robot.time() - calm_since >= sup.settle_time - 1e-9:
                return None
        return loop.end_at_rest(
            skill,
            progress,
            "aborted",
            f"the scene was not judged normal for {sup.settle_time:g} s within "
            f"{sup.settle_timeout:g} s",
            ticker.last_decision,
        )
