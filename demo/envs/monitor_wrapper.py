"""The mixture-of-experts monitor, and optionally the supervisor, around a task environment.

Every monitor tick the environment reports (``info["ticks"]``: at the monitor's rate, 50 Hz in
pouring, 40 Hz in box grasping) is judged by the scenario's monitor, built from the task's
models as the rollout builds it (:func:`demo.run.rollout.build_monitor`), one monitored skill
execution at a time (the filter restarts with each). ``info`` gains, for each tick, its
``decision`` (plain values: ``anomaly`` after the majority filter, ``raw``, ``confidence``,
``expert``, ``state``, ``unfamiliar`` and ``unfamiliarities``, the parts new to the models, in
words), and ``decision``, the last tick's (None in a step without a tick).

With a reaction (``halt`` or ``retreat``; default the scenario's supervisor policy, ``none``
watching only), a confirmed anomaly in the skill or settle phase replaces the policy's actions
by the supervisor's motion and hold (:mod:`demo.envs.reaction`); so does a confirmed unfamiliar
setup with the scenario's ``on_unfamiliar: halt`` (a halt), and failing sensors with
``on_sensor_fault: halt`` or none left that can judge (a halt). The episode then ends as the
project's records end: ``terminated``, ``info["status"] == "halted"``, the reason as the
executor words it. ``recover`` (retry the skill) is the executor's alone: use ``moe-demo run``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from demo.envs.reaction import REACTIONS, Reaction
from demo.envs.ticks import observation_of
from demo.run.models import TaskModels, load_models, models_dir
from demo.run.rollout import build_monitor
from detectors.contracts import Decision
from skills.execution.control import REACTING_PHASES
from skills.supervisor import halt_cause

POLICIES = ("none", *REACTIONS)


def decision_info(decision: Decision) -> dict[str, Any]:
    """A decision as plain values, for ``info``."""
    return {
        "anomaly": bool(decision.anomaly),
        "raw": bool(decision.raw),
        "confidence": float(decision.confidence),
        "expert": decision.expert,
        "state": decision.state,
        "unfamiliar": bool(decision.unfamiliar),
        "unfamiliarities": [u.describe() for u in decision.unfamiliarities],
        "sensor_faults": [f.describe() for f in decision.sensor_faults],
        "blind": bool(decision.blind),
    }


class MonitorWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Judges a :class:`demo.envs.task_env.TaskEnv`'s ticks with the monitor and reacts.

    Args:
        env: A task environment (wrapped or not).
        policy: ``none`` (watch only), ``halt`` or ``retreat``; default the scenario's
            supervisor policy.
        models: The model directory (default the scenario's ``models``, else the shipped
            ``models/TASK``).

    Attributes:
        models: The task's models (:class:`demo.run.models.TaskModels`), from
            ``models_directory``.
        monitor: The episode's :class:`detectors.Monitor` (a new one every ``reset``).
        judged: The last step's ``(tick info, Decision)`` pairs, in order (what a recorder
            keeps).

    Raises:
        ValueError: ``recover`` or an unknown policy.
        MissingModelsError: The task's models are missing (the message names the command).
    """

    def __init__(self, env: gym.Env, policy: str | None = None, models: str | None = None):
        gym.utils.RecordConstructorArgs.__init__(self, policy=policy, models=models)
        super().__init__(env)
        base = env.unwrapped
        self.scenario, self.task = base.scenario, base.task
        self.policy = self.scenario.supervisor.type if policy is None else policy
        if self.policy not in POLICIES:
            raise ValueError(
                f"policy: {self.policy!r}; MonitorWrapper reacts with {', '.join(POLICIES)} "
                "(recover retries skills, which only the project's executor does: moe-demo run)"
            )
        settings = self.scenario.monitor
        directory = models_dir(self.task.name, models or self.scenario.models)
        self.models_directory = directory
        self.models: TaskModels = load_models(
            self.task.name,
            directory,
            need_gmr="gmr" in settings.experts,
            need_vlm="vlm" in settings.experts,
        )
        self.monitor = None
        self.judged: list[tuple[dict[str, Any], Decision]] = []
        self._reaction: Reaction | None = None
        self._reason = ""

    def reset(self, **kwargs: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        base = self.env.unwrapped
        self.monitor = build_monitor(self.scenario.monitor, self.task, self.models, base.world)
        self._execution: int | None = None
        self._reaction, self.judged = None, []
        self._obs = obs
        info["decision"] = None
        return obs, info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        if self._reaction is not None:
            action = self._reaction.next_action()  # the supervisor's, not the policy's
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.judged, acting = [], None
        for tick in info["ticks"]:
            decision = self._judge(tick)
            tick["decision"] = decision_info(decision)
            self.judged.append((tick, decision))
            if acting is None and tick["phase"] in REACTING_PHASES and self._acts_on(decision):
                acting = (tick, decision)
        info["decision"] = info["ticks"][-1]["decision"] if info["ticks"] else None
        if not (terminated or truncated):
            if self._reaction is None and acting is not None:
                self._begin(obs, *acting)
            elif self._reaction is not None and self._reaction.over:
                info |= self.env.unwrapped.end("halted", self._reason)
                terminated = True
        self._obs = obs
        return obs, reward, terminated, truncated, info

    def _judge(self, tick: dict[str, Any]) -> Decision:
        """The monitor's decision on one tick; a new execution resets the monitor first."""
        if tick["execution"] != self._execution:
            self.monitor.reset(tick["skill"])
            self._execution = tick["execution"]
        return self.monitor.step(observation_of(tick))

    def _acts_on(self, decision: Decision) -> bool:
        """Whether the supervisor reacts to ``decision``: an anomaly, or a halt it calls for
        without one (:func:`skills.supervisor.halt_cause`: failing sensors, an unfamiliar
        setup); never under ``none``."""
        if self.policy == "none":
            return False
        return decision.anomaly or halt_cause(decision, self.scenario.supervisor) is not None

    def _begin(self, obs: dict[str, Any], tick: dict[str, Any], decision: Decision) -> None:
        """Start the reaction to ``decision`` from the step's last setpoint."""
        base = self.env.unwrapped
        period = base.control_steps_per_action * base.control_period
        supervisor = self.scenario.supervisor
        if decision.anomaly:
            kind, who, unfamiliar, sensor_fault = self.policy, decision.expert, None, None
            self._reason = f"{self.policy} on an anomaly flagged by {decision.expert}"
        else:  # the supervisor's halt on something else: the executor's rule and words
            cause = halt_cause(decision, supervisor)
            kind, who = "halt", cause.who
            unfamiliar, sensor_fault = cause.unfamiliar, cause.sensor_fault
            self._reason = cause.reason
        self._reaction = Reaction(kind, base.skill, obs, supervisor, period)
        base.begin_reaction(who, unfamiliar, sensor_fault)
