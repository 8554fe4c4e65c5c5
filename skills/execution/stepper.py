"""Advancing a DMP skill under the impedance controller: one try of a skill.

The DMP is integrated every ``skill_period`` (100 Hz by default: its Python integration costs
more than the whole controller), with the tracking error ``[p_d - p, 2 log(q_d q^-1)]`` of the
last DMP setpoint against the measured TCP pose for phase stopping. Between updates the
setpoint is extrapolated with the DMP's twist (first order)::

    p_cmd = p_d + v_d l,    q_cmd = exp_rotvec(w_d l) * q_d,    l = steps since the update * dt

so the controller still gets a smooth setpoint every control step.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from skills.dmp import CartesianDMP
from skills.execution.control import ControlLoop, Result
from skills.library import SkillDefinition
from skills.quaternion import quat_error, quat_from_rotvec, quat_multiply
from skills.robot import Robot

Pose = tuple[np.ndarray, np.ndarray]  # position (3,) m, quaternion (4,) xyzw
Setpoint = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # p m, q, v m/s, w rad/s


def extrapolate(
    p: np.ndarray, q: np.ndarray, v: np.ndarray, w: np.ndarray, lead: float
) -> Setpoint:
    """The setpoint ``lead`` s after the pose ``(p, q)`` (m, xyzw, base frame) at the twist
    ``(v, w)`` (m/s, rad/s, base frame), to first order (see the module docstring); the twist
    is passed on unchanged. ``lead`` 0 gives ``(p, q)`` itself."""
    q_cmd = quat_multiply(quat_from_rotvec(w * lead), q) if lead else q
    return p + v * lead, q_cmd, v, w


class DMPSetpoints:
    """The setpoint of every control step from a reset DMP (see the module docstring).

    Args:
        robot: The robot (its TCP pose for the tracking error, its control period).
        dmp: The DMP, reset for this try.
        steps_per_update: Control steps per DMP update.
        start: The pose the DMP was reset at (the tracking error's first setpoint).
    """

    def __init__(self, robot: Robot, dmp: CartesianDMP, steps_per_update: int, start: Pose):
        self.robot = robot
        self.dmp = dmp
        self.steps_per_update = steps_per_update
        self._dt_update = steps_per_update * robot.control_period
        self._since_update = steps_per_update  # update on the first step
        self._p, self._q = start
        self._v, self._w = np.zeros(3), np.zeros(3)

    def next(self) -> Setpoint:
        """The setpoint for the coming control step (a DMP update when one is due)."""
        robot = self.robot
        if self._since_update >= self.steps_per_update:
            p, q = robot.tcp_pose()
            error = np.concatenate((self._p - p, quat_error(self._q, q)))
            self._p, self._q, self._v, self._w, _ = self.dmp.step(
                self._dt_update, tracking_error=error
            )
            self._since_update = 0
        lead = self._since_update * robot.control_period
        self._since_update += 1
        return extrapolate(self._p, self._q, self._v, self._w, lead)

    @property
    def finished(self) -> bool:
        """The DMP is done and its last update's interval has been commanded."""
        return self.dmp.done and self._since_update >= self.steps_per_update


class SkillStepper:
    """Runs one try of a DMP skill, from its start or resumed at a phase.

    Args:
        loop: The control loop (robot, setpoints, ticks).
        dmps: A fitted DMP per skill id (learned in the skill's object frame).
        steps_per_update: Control steps per DMP update (``skill_period`` / control period).
    """

    def __init__(self, loop: ControlLoop, dmps: Mapping[str, CartesianDMP], steps_per_update: int):
        self.loop = loop
        self.dmps = dmps
        self.steps_per_update = steps_per_update

    def run(self, skill: SkillDefinition, progress: float = 0.0) -> Result:
        """One try of ``skill``, from its start or (``progress`` in (0, 1]) resumed at that
        phase; at 1 only the convergence to the goal is left (no forcing term, see
        :meth:`CartesianDMP.reset`).

        A try is a new monitored execution, under the skill's stiffness. A resume goes on from
        the setpoint (and its twist) the recovery left it at; a try from the start, from the
        measured TCP pose. Returns None when the DMP is done, else what ended the try (an
        outcome, a ``timeout`` after ``timeout_factor`` times the DMP's duration, or a
        recovering reaction's interruption).
        """
        loop, dmp = self.loop, self.dmps[skill.id]
        robot, commander = loop.robot, loop.commander
        robot.set_gains(np.asarray(skill.stiffness))
        loop.ticker.begin_execution(skill)
        if progress == 0.0:
            loop.ticker.forget_force_reference(skill)  # the try's first tick sets it
        start, start_twist = robot.tcp_pose(), None
        if commander.setpoint is not None and progress > 0.0:
            start, start_twist = commander.pose(), commander.twist()
        object_pose = robot.object_pose(skill.object)
        dmp.reset(
            start_pose=start, object_pose=object_pose, start_twist=start_twist, progress=progress
        )
        q_ref = skill.keyframes[0].quaternion()
        timeout = skill.timeout_factor * dmp.tau
        t0 = robot.time()
        setpoints = DMPSetpoints(robot, dmp, self.steps_per_update, start)
        while True:
            commander.command(*setpoints.next())
            result = loop.advance(skill, dmp.progress, "skill", q_ref)
            if result is not None:
                return result
            if setpoints.finished:
                return None
            if robot.time() - t0 > timeout:
                return loop.outcome(
                    "timeout", f"skill {skill.id!r} did not converge in {timeout:.1f} s", skill.id
                )
