"""The project's tasks as Gymnasium environments, registered on import.

    import gymnasium as gym
    import demo.envs  # registers MoEDemo/Pouring-v0 and MoEDemo/BoxGrasping-v0

    env = gym.make("MoEDemo/Pouring-v0", scenario="pouring/overshoot.yaml")

Importing this module imports Gymnasium only: the environments, the monitor and PyBullet load
when an environment is made.

    :mod:`~demo.envs.spaces`          the action and observation spaces
    :mod:`~demo.envs.ticks`           a monitor tick as ``info`` reports it
    :mod:`~demo.envs.task_env`        ``TaskEnv``: a scenario of a task, one setpoint a step
    :mod:`~demo.envs.dmp_policy`      ``DMPPolicy``: the project's DMP executor as a policy
    :mod:`~demo.envs.reaction`        the supervisor's halt and retreat as setpoint actions
    :mod:`~demo.envs.monitor_wrapper` ``MonitorWrapper``: the monitor and supervisor around one
    :mod:`~demo.envs.record`          ``RecordEpisodes``: the project's logs and records of one

Usage: ``docs/gymnasium.md``.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENV_IDS = {"pouring": "MoEDemo/Pouring-v0", "box_grasping": "MoEDemo/BoxGrasping-v0"}

for _task, _id in ENV_IDS.items():
    if _id not in registry:  # a reload registers nothing twice
        register(id=_id, entry_point="demo.envs.task_env:TaskEnv", kwargs={"task": _task})
