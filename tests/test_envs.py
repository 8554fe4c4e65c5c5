"""The Gymnasium environments (demo.envs): registration, the API checker, rates, seeds, errors."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import demo.envs
from demo.bench.env_overhead import EnvOverheadError, env_overhead
from demo.envs.dmp_policy import DMPPolicy
from demo.envs.monitor_wrapper import MonitorWrapper
from demo.envs.record import RecordEpisodes
from demo.envs.spaces import make_action
from demo.envs.task_env import TaskEnv
from demo.run.rollout import build_world, episode_rng, load_inputs

IDS = tuple(demo.envs.ENV_IDS.values())


def _hold(obs: dict) -> dict:
    """Hold the measured TCP pose (a held setpoint, progress 0, the first skill)."""
    return make_action(obs["ee_position"], obs["ee_quaternion"])


def test_importing_the_package_registers_both_tasks_and_loads_no_simulator():
    code = (
        "import sys, gymnasium, demo.envs; "
        "print(sorted(i for i in gymnasium.registry if i.startswith('MoEDemo/')), "
        "[m for m in ('pybullet', 'torch', 'demo.envs.task_env') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "['MoEDemo/BoxGrasping-v0', 'MoEDemo/Pouring-v0'] []"


@pytest.mark.needs_models
@pytest.mark.parametrize("env_id", IDS)
def test_the_api_checker_passes_with_and_without_the_monitor(env_id):
    with warnings.catch_warnings():
        # The checker warns of unbounded observation boxes and of an action box not in
        # [-1, 1]: a setpoint is in m and rad/s, on purpose (demo.envs.spaces).
        warnings.simplefilter("ignore")
        env = gym.make(env_id, render_mode="rgb_array")
        check_env(env.unwrapped)
        env.close()
        wrapped = MonitorWrapper(gym.make(env_id, render_mode="rgb_array").unwrapped)
        check_env(wrapped)
        wrapped.close()


def test_a_step_is_10_ms_and_ticks_and_frames_come_at_the_scenarios_rates():
    """Pouring: 100 Hz steps of 5 control steps at 500 Hz, 50 Hz ticks, a 12.5 Hz camera."""
    env = gym.make("MoEDemo/Pouring-v0")
    obs, info = env.reset()
    stiffness = env.unwrapped.skill.stiffness[2]  # N/m, the approach's along z
    action = _hold(obs)
    steps = 80  # 0.8 s
    ticks = frames = 0
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(action)
        ticks += len(info["ticks"])
        frames += obs["frame_fresh"]
        assert not (terminated or truncated)
    env.close()
    assert obs["time"][0] == pytest.approx(steps * 0.01)  # s
    assert ticks == 40  # 0.8 s at 50 Hz
    assert frames == 10  # 0.8 s at 12.5 Hz
    assert info["ticks"] == [] or info["ticks"][-1]["skill"] == "approach"
    # held 0.8 s: the TCP stays on its setpoint but for the sag of the bottle's weight on the
    # impedance, F_z / K_z (5 N at 1500 N/m: 3.5 mm)
    offset = obs["ee_position"] - action["position"]
    assert obs["wrench"][2] < -3.0  # N: the wrist carries the bottle
    assert np.linalg.norm(offset[:2]) < 2e-4  # m
    assert offset[2] == pytest.approx(obs["wrench"][2] / stiffness, abs=3e-4)  # m


def test_an_episode_of_a_seed_is_the_rollouts_episode_of_that_seed():
    """reset(seed=S) is episode 0 of seed S, each reset() the next, options pick one: the
    glass stands where the project's world of that episode puts it (randomised by 3 cm)."""
    env = TaskEnv("pouring", "pouring/nominal.yaml")
    inputs = load_inputs("pouring/nominal.yaml", seed=7, need_models=False)

    def glass_in_rollout(episode: int) -> np.ndarray:
        world = build_world(inputs.scenario, inputs.task, episode_rng(inputs.scenario, episode))
        try:
            return np.concatenate(world.robot.object_pose("glass"))
        finally:
            world.close()

    first, _ = env.reset(seed=7)
    second, info = env.reset()
    again, _ = env.reset(seed=7, options={"episode": 1})
    env.close()
    assert info["episode"] == 1 and info["seed"] == 7
    np.testing.assert_array_equal(first["objects"]["glass"], glass_in_rollout(0))
    np.testing.assert_array_equal(second["objects"]["glass"], glass_in_rollout(1))
    np.testing.assert_array_equal(again["objects"]["glass"], second["objects"]["glass"])
    assert np.linalg.norm(first["objects"]["glass"][:2] - second["objects"]["glass"][:2]) > 1e-4


def test_next_skill_steps_through_the_skills_then_settles_and_succeeds_on_time():
    """The settle phase holds 1 s (100 steps) after the last skill; the episode then ends as
    a success only if the task's criterion holds (nothing was poured here: it does not)."""
    env = gym.make("MoEDemo/BoxGrasping-v0")
    obs, info = env.reset()
    seen = [info["skill"]]
    for _ in range(4):  # approach -> push_down -> move_closer -> rotate -> settle
        obs, _, _, _, info = env.step(dict(_hold(obs), next_skill=1))
        seen.append(info["skill"] if info["phase"] == "skill" else info["phase"])
    assert seen == ["approach", "push_down", "move_closer", "rotate", "settle"]
    t_settle = obs["time"][0] - 0.01
    steps = 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(_hold(obs))
        steps += 1
    env.close()
    assert terminated and info["status"] == "success"
    assert obs["time"][0] - t_settle == pytest.approx(1.0, abs=0.011)  # s
    assert info["success"] is False  # the box was never grasped
    assert info["ticks"][-1]["skill"] == "rotate" and info["ticks"][-1]["progress"] == 1.0


def test_a_time_limit_truncates_the_episode_as_a_timeout():
    env = TaskEnv("pouring", time_limit=0.2)
    obs, _ = env.reset()
    truncated = terminated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(_hold(obs))
    env.close()
    assert truncated and not terminated and info["status"] == "timeout"
    assert obs["time"][0] == pytest.approx(0.2)  # s


def test_render_gives_the_presentation_view():
    env = TaskEnv("pouring", render_mode="rgb_array")
    env.reset()
    frame = env.render()
    env.close()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 5.0


def test_bad_input_is_refused_with_what_was_wrong():
    with pytest.raises(ValueError, match="a pouring scenario; this environment runs box_grasping"):
        TaskEnv("box_grasping", "pouring/nominal.yaml")
    with pytest.raises(ValueError, match="action_hz: 30 Hz does not divide the control rate 500"):
        TaskEnv("pouring", action_hz=30)
    with pytest.raises(ValueError, match="render_mode"):
        TaskEnv("pouring", render_mode="human")
    env = TaskEnv("pouring")
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    obs, _ = env.reset()
    with pytest.raises(ValueError, match=r"action: missing \['twist'\]"):
        env.step({k: v for k, v in _hold(obs).items() if k != "twist"})
    with pytest.raises(ValueError, match=r"action\['position'\]: expected 3 finite numbers"):
        env.step(dict(_hold(obs), position=[0.4, np.nan, 0.3]))
    with pytest.raises(ValueError, match=r"action\['quaternion'\]: norm 0"):
        env.step(dict(_hold(obs), quaternion=np.zeros(4)))
    with pytest.raises(ValueError, match=r"action\['progress'\]: 1.5 is outside \[0, 1\]"):
        env.step(dict(_hold(obs), progress=[1.5]))
    with pytest.raises(ValueError, match="episode must be a whole number"):
        env.reset(options={"episode": -1})
    with pytest.raises(ValueError, match="seed: .* is outside"):
        env.reset(seed=2**31)
    env.close()
    with pytest.raises(ValueError, match="recover retries skills"):
        MonitorWrapper(TaskEnv("pouring"), policy="recover")
    with pytest.raises(ValueError, match="wrap a MonitorWrapper"):
        RecordEpisodes(TaskEnv("pouring"))
    with pytest.raises(ValueError, match="make it with action_hz=100"):
        DMPPolicy.for_env(TaskEnv("pouring", action_hz=50))


def test_the_overhead_benchmark_refuses_to_time_nothing():
    with pytest.raises(EnvOverheadError, match="repeats must be >= 1"):
        env_overhead(repeats=0)


@pytest.mark.slow
@pytest.mark.needs_models
def test_the_overhead_benchmark_times_the_same_episode_both_ways():
    figures = env_overhead("box_grasping/nominal.yaml", repeats=1)
    assert figures["ticks"] == 462 and figures["sim_seconds"] == pytest.approx(11.55)  # s
    assert 0.5 < figures["env_overhead_ratio"] < 2.0
