"""The project's DMP executor as a policy: observations in, setpoints out.

At every environment step (a DMP update: the environment's 100 Hz is the executor's
``skill_period``) the running skill's DMP is integrated one update with the tracking error of
its last setpoint against the measured TCP pose (phase stopping), and its pose, twist and
phase are the action; the environment moves the pose on with the twist between updates, as
the executor does. A skill whose DMP is done hands over to the next, which starts from the
measured TCP pose in its object's frame as perceived now; after the last skill the last
commanded pose is held (the settle phase). The arithmetic is the executor's
(:mod:`skills.execution.stepper`), so an episode through the environment reproduces a
``moe-demo run`` episode's log, array for array, until a supervisor reacts.

The executor's skill timeout is not reproduced: the environment's ``time_limit`` ends a run
that does not converge.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from demo.envs.spaces import make_action
from demo.run.models import load_dmps, models_dir
from skills.dmp import CartesianDMP
from skills.execution.settings import ExecutorSettings
from skills.library import SkillDefinition
from skills.quaternion import quat_error


class DMPPolicy:
    """The DMP executor's setpoints as a policy of :class:`demo.envs.task_env.TaskEnv`.

    Args:
        skills: The task's skills, in execution order.
        dmps: A fitted DMP per skill id (learned in the skill's object frame).
        update_period: s between DMP updates: the environment's step.

    ``policy(obs)`` each step; an observation at time 0 begins a new episode (or call
    :meth:`reset`).
    """

    def __init__(
        self,
        skills: Sequence[SkillDefinition],
        dmps: Mapping[str, CartesianDMP],
        update_period: float,
    ) -> None:
        missing = [s.id for s in skills if s.id not in dmps]
        if missing:
            raise ValueError(f"no DMP for skills {missing}; train them first")
        self.skills = list(skills)
        self.dmps = dmps
        self.update_period = update_period
        self.reset()

    @classmethod
    def for_env(cls, env: Any) -> DMPPolicy:
        """The policy with the DMPs of the environment's task (the scenario's model directory,
        as the rollout loads them).

        Raises:
            ValueError: The environment's step is not the executor's DMP update period.
            MissingModelsError: The task's DMPs are missing (the message names the command).
        """
        env = env.unwrapped
        period = env.control_steps_per_action * env.control_period
        want = ExecutorSettings.skill_period
        steps = round(want / env.control_period)
        if env.control_steps_per_action != steps:
            raise ValueError(
                f"DMPPolicy updates every {want} s; the environment steps every {period:g} s "
                f"(make it with action_hz={1.0 / want:g})"
            )
        task = env.task
        directory = models_dir(task.name, env.scenario.models)
        return cls(task.skills, load_dmps(directory / "dmps.json", task.name), period)

    def reset(self) -> None:
        """A new episode: the first skill starts on the first call."""
        self._index = -1
        self._settling = False
        self._p = self._q = None

    def __call__(self, obs: Mapping[str, Any], info: Mapping[str, Any] | None = None) -> dict:
        """The action for this step from the observation (``info`` is not needed)."""
        next_skill = False
        if obs["time"][0] == 0.0:  # a new episode's first step
            self.reset()
        if self._index < 0:
            self._start(0, obs)
        elif not self._settling and self.dmps[self.skills[self._index].id].done:
            next_skill = True
            if self._index + 1 < len(self.skills):
                self._start(self._index + 1, obs)
            else:
                self._settling = True
        if self._settling:  # hold the last commanded pose at rest
            setpoint = obs["setpoint"]
            return make_action(setpoint[:3], setpoint[3:7], None, 1.0, next_skill)
        dmp = self.dmps[self.skills[self._index].id]
        p, q = obs["ee_position"], obs["ee_quaternion"]
        error = np.concatenate((self._p - p, quat_error(self._q, q)))
        self._p, self._q, v, w, _ = dmp.step(self.update_period, tracking_error=error)
        return make_action(self._p, self._q, np.concatenate((v, w)), dmp.progress, next_skill)

    def _start(self, index: int, obs: Mapping[str, Any]) -> None:
        """Reset skill ``index``'s DMP at the measured TCP pose, in its object's frame as the
        robot perceives it now."""
        skill = self.skills[index]
        start = (np.array(obs["ee_position"]), np.array(obs["ee_quaternion"]))
        pose = obs["objects"][skill.object]
        self.dmps[skill.id].reset(start_pose=start, object_pose=(pose[:3], pose[3:]))
        self._index = index
        self._p, self._q = start
