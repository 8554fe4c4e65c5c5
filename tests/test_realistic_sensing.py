"""Realistic sensing: a camera whose frames arrive after its latency, a wrist whose estimate
errs at rest by the posture, and training that stays on ideal sensors.

The camera: 35 ms + |N(0, 1 ms)| from capture to arrival (an OAK camera over USB3, about 33 ms
with a std under 1 ms: docs.luxonis.com DepthAI "Latency measurement"), at the shipped tasks'
monitor and camera rates, on the fake robot. The wrist: the estimate a Panda read at rest,
(1.40, -0.37, 1.72) N and (0.003, 0.45, -0.15) Nm (franka_ros issue 404), as joint-torque
offsets through the Jacobian, read in PyBullet without stepping.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from demo.config.loader import ConfigError
from demo.config.scenario import load_scenario, load_scenario_and_task
from demo.config.seeds import (
    FAULT_WORD,
    SENSING_WORD,
    episode_entropy,
    fault_generator,
    padded_words,
    sensing_generator,
)
from demo.config.task import load_task
from demo.run.rollout import build_world, episode_rng, with_sensing
from robots.config import LIBFRANKA_START_Q, PANDA_READY_Q, SensorsConfig
from robots.faults import CameraDelayConfig, CameraLatency, FaultySensors, draw_faults
from skills.execution.settings import ExecutorSettings
from skills.execution.ticker import MonitorTicker
from skills.fake_robot import FakeRobot
from skills.library import ExpectedState, Keyframe, SkillDefinition

REPO = Path(__file__).resolve().parents[1]
LATENCY, JITTER = 0.035, 0.001  # s, the camera of scenarios/realistic/
REST = (1.40, -0.37, 1.72, 0.003, 0.45, -0.15)  # N, Nm: franka_ros issue 404, at rest
OBJECT = (np.array((0.5, 0.1, 0.0)), np.array((0.0, 0.0, 0.0, 1.0)))
SKILL = SkillDefinition(
    id="reach",
    description="move the tool above the object",
    object="target",
    keyframes=(Keyframe(t=1.0, position=(0.0, 0.0, 0.2)),),
    expected_states=(ExpectedState(0.0, 1.0, ("pre",)),),
)


def _nominal(task: str, overrides=()):
    return load_scenario(REPO / "scenarios" / task / "nominal.yaml", overrides)


def _realistic(task: str, overrides=()):
    """The task's nominal scenario with realistic sensing (scenarios/realistic/)."""
    return load_scenario(REPO / "scenarios/realistic" / task / "nominal.yaml", overrides)


def _camera(robot: FakeRobot) -> list[float]:
    """Give the fake robot a camera whose n-th frame carries n in every pixel; the list it
    returns fills with the s each frame is taken at."""
    taken: list[float] = []

    def render() -> np.ndarray:
        taken.append(robot.time())
        return np.full((4, 4, 3), len(taken), np.uint8)

    robot.render = render
    return taken


def _ticks(reader, robot: FakeRobot, monitor_hz: float, camera_hz: float, seconds: float):
    """The ticks of ``seconds`` of a still skill at the given rates (1 kHz control), as
    :class:`MonitorTicker` runs them reading ``reader`` (``robot``, or a layer over it)."""
    settings = ExecutorSettings(
        control_steps_per_tick=round(1000 / monitor_hz), camera_period=1.0 / camera_hz
    )
    ticker = MonitorTicker(reader, None, settings)
    ticks = []
    for _ in range(round(seconds * monitor_hz)):
        for _ in range(settings.control_steps_per_tick):
            robot.step()
        ticks.append(ticker.tick(SKILL, 0.5, "skill", OBJECT[1]))
    return ticks


def _frames(ticks) -> list[tuple[float, float | None, int]]:
    """(tick s, capture s or None, frame number) of every tick that delivered a frame."""
    return [
        (k.t, k.observation.frame_t, int(k.observation.frame[0, 0, 0]))
        for k in ticks
        if k.observation.frame is not None
    ]


# --- the camera -------------------------------------------------------------------------------


@pytest.mark.parametrize("task", ["pouring", "box_grasping"])
def test_frames_arrive_35_ms_after_capture_at_the_first_tick_after_with_their_capture_time(task):
    scenario = _realistic(task)
    camera, rates, tick = scenario.camera, scenario.rates, scenario.rates.monitor_period
    assert (camera.latency, camera.latency_jitter) == (LATENCY, JITTER)
    robot = FakeRobot(objects={"target": OBJECT})
    taken = _camera(robot)
    sensors = with_sensing(scenario, 0, robot)  # the rollout's and the environment's layer
    ticks = _ticks(sensors, robot, rates.monitor_hz, camera.rate_hz, 5.0)
    # the same draws again: 35 ms and a half-normal jitter of std 1 ms per frame
    lags = CameraLatency(LATENCY, JITTER, sensing_generator(scenario.seed, 0))
    arrived = _frames(ticks)
    assert [n for _, _, n in arrived] == list(range(1, len(arrived) + 1))  # each, in order
    assert len(arrived) >= len(taken) - 1  # the last one may be on its way still
    for t, frame_t, n in arrived:
        lag = lags.draw()
        assert LATENCY <= lag <= LATENCY + 5 * JITTER
        assert frame_t == taken[n - 1]  # s: it carries its capture time
        # handed over at the first tick on or after its arrival, not with the next frame: at
        # both tasks' rates (20 and 25 ms ticks) the second tick after its capture
        assert frame_t + lag <= t + 1e-9 < frame_t + lag + tick
        assert t - frame_t == pytest.approx(2 * tick, abs=1e-9)
    # The monitor's frame age holds: from the first frame on, the latest frame at every tick
    # is younger than the limit (auto: three camera periods), so the latency never reads as a
    # missing or stale frame.
    latest = None
    for k in ticks:
        latest = k.observation.frame_t if k.observation.frame is not None else latest
        if latest is not None:
            assert k.t - latest < scenario.monitor.max_frame_age


def test_a_camera_without_latency_is_read_only_as_frames_are_taken():
    scenario = _nominal("pouring", (("camera.latency", 0.0), ("camera.latency_jitter", 0.0)))
    robot = FakeRobot(objects={"target": OBJECT})
    assert with_sensing(scenario, 0, robot) is robot  # no layer at all: frames as taken
    # A camera_delay on a camera without a latency of its own: its late frames come with the
    # next frame taken, never between frames.
    taken = _camera(robot)
    delay = CameraDelayConfig(onset=0.0, duration=10.0, latency=0.1, jitter=0.0)
    rng = np.random.default_rng(0)
    ticks = _ticks(FaultySensors(robot, draw_faults((delay,), rng), rng), robot, 50, 12.5, 2.0)
    delivered = _frames(ticks)
    assert delivered and all(t in taken and frame_t < t for t, frame_t, _ in delivered)


def test_the_jitter_draws_from_its_own_stream_and_leaves_the_faults_draws_alone():
    delay = CameraDelayConfig(onset=1.0, duration=2.0, latency=0.3, jitter=0.02)
    states = []
    for latency in (None, CameraLatency(LATENCY, JITTER, sensing_generator(100, 3))):
        robot = FakeRobot(objects={"target": OBJECT})
        _camera(robot)
        rng = fault_generator(100, 3)
        sensors = FaultySensors(robot, draw_faults((delay,), rng), rng, latency)
        drawn = [(f.start, f.end, f.params) for f in sensors.faults]
        _ticks(sensors, robot, 50.0, 12.5, 4.0)
        states.append((drawn, rng.bit_generator.state))
    assert states[0] == states[1]  # the same faults, and the same draws for each frame
    # The stream's words: the episode's, the third written out, then ASCII "sns!", a fourth
    # word that no other stream (dev, test, the faults) has.
    words = padded_words(sensing_generator(100, 3).bit_generator.seed_seq.entropy)
    assert words == (100, 3, 0, SENSING_WORD) and SENSING_WORD != FAULT_WORD
    assert padded_words(episode_entropy(100, 3, "test"))[3] == 0


def test_the_realistic_sensors_leave_the_worlds_draws_alone():
    path = REPO / "scenarios/box_grasping/nominal.yaml"
    realistic, task = load_scenario_and_task(path, (("sensors.rest_wrench", list(REST)),))
    ideal, _ = load_scenario_and_task(
        path, (("camera.latency", 0.0), ("camera.latency_jitter", 0.0))
    )
    states = []
    for scenario in (realistic, ideal):
        with build_world(scenario, task, episode_rng(scenario, 2)) as world:
            states.append(world.rng.bit_generator.state)
    assert states[0] == states[1]  # the world, the anomaly and the noise draw the same


def test_a_latency_the_frame_age_cannot_hold_is_refused():
    with pytest.raises(ConfigError, match="max_frame_age"):
        _nominal("pouring", (("camera.latency", 0.3),))  # auto: 3 x 0.08 s = 0.24 s


# --- the wrist --------------------------------------------------------------------------------


def _biased(q):
    """A Panda in posture ``q`` (7,) rad, and the difference (6,) between its wrench read with
    and without the rest wrench: the bias alone (no noise, no filter, no step between)."""
    from demo.bench.controller_checks import make_sim
    from robots.wrench import WristSensor

    sim = make_sim(sensors=SensorsConfig(rest_wrench=REST))
    sim.panda.reset(np.asarray(q))
    plain = WristSensor(sim.panda, SensorsConfig(), sim.world.config.gravity, 0.004)
    return sim, sim.sensor.read() - plain.read()


def test_the_wrist_reads_the_reported_error_at_rest_in_the_reference_posture():
    sim, bias = _biased(LIBFRANKA_START_Q)
    np.testing.assert_allclose(bias[:3], REST[:3], atol=1e-9)  # N, base frame
    # The report's torque is about its K frame (the TCP); the sensor's about the hand origin:
    # they differ by the TCP's lever on the force.
    tcp = np.asarray(sim.panda.tcp_state()[0])
    hand = pb.getLinkState(
        sim.panda.body_id,
        sim.panda.sensor_joint,
        computeForwardKinematics=1,
        physicsClientId=sim.world.client,
    )
    lever = np.cross(tcp - np.asarray(hand[4]), bias[:3])
    np.testing.assert_allclose(bias[3:] - lever, REST[3:], atol=1e-6)  # Nm
    np.testing.assert_allclose(sim.sensor.error_at_rest(), bias, atol=1e-6)
    sim.world.close()


def test_the_error_is_a_function_of_the_posture_alone():
    a, at_ready = _biased(PANDA_READY_Q)
    b, _ = _biased(PANDA_READY_Q)  # another world, as another episode
    error = a.sensor.error_at_rest()
    np.testing.assert_allclose(error, at_ready, atol=1e-6)  # what the reading carries
    assert np.array_equal(b.sensor.error_at_rest(), error)
    a.panda.reset(np.asarray(LIBFRANKA_START_Q))
    a.panda.reset(np.asarray(PANDA_READY_Q))
    assert np.array_equal(a.sensor.error_at_rest(), error)  # back in the pose: the same
    # In another posture it reads otherwise, of the report's size (2.3 N).
    assert np.linalg.norm(at_ready[:3] - np.asarray(REST[:3])) > 0.1  # N
    assert 1.0 < np.linalg.norm(at_ready[:3]) < 5.0  # N
    for sim in (a, b):
        sim.world.close()


@pytest.mark.slow
@pytest.mark.needs_models
@pytest.mark.parametrize("task", ["pouring", "box_grasping"])
def test_over_a_nominal_episode_the_error_reads_2_to_4_N(task):
    """The error along each task's nominal episode 0, open loop: 2-4 N (the report: 2.3 N in
    libfranka's start posture), larger where the arm's Jacobian is worse conditioned."""
    from demo.run.rollout import Harness, build_rollout, load_inputs

    inputs = load_inputs(REPO / "scenarios" / task / "nominal.yaml")
    sensors = replace(inputs.scenario.sensors, rest_wrench=REST)
    scenario = replace(inputs.scenario, sensors=sensors)
    sizes = []
    harness = Harness(monitor=False, record=False, camera_period=None)
    with build_rollout(scenario, inputs.task, inputs.models, policy="none", harness=harness) as r:
        sensor = r.world.robot.sensor
        r.executor.settings.hooks_post.append(
            lambda tick: sizes.append(np.linalg.norm(sensor.error_at_rest()[:3]))
        )
        assert r.run().status == "success"
    assert 2.0 <= min(sizes) and max(sizes) <= 4.0  # N


# --- training ---------------------------------------------------------------------------------


@pytest.mark.parametrize("task_name", ["pouring", "box_grasping"])
def test_training_simulates_ideal_sensors_whatever_the_scenario_files_turn_on(task_name):
    from demo.training.plan import autonomous_scenarios, training_scenario, vlm_data_plan

    task = load_task(task_name)
    assert task.training.sensing == "ideal"
    realistic = _realistic(task_name, (("sensors.rest_wrench", list(REST)),))
    assert realistic.camera.latency == LATENCY  # what the monitor meets when it runs
    trained = training_scenario(task, realistic)
    assert trained.camera.latency == trained.camera.latency_jitter == 0.0
    assert trained.sensors.rest_wrench == (0.0,) * 6
    assert trained.sensors.lowpass_hz == realistic.sensors.lowpass_hz  # the rest stays
    assert trained.randomisation == realistic.randomisation
    runs = autonomous_scenarios(task, realistic, 3)
    for scenario in [*runs, *(s for _, s, _ in vlm_data_plan(task))]:
        assert not scenario.camera.delays_frames and not any(scenario.sensors.rest_wrench)
    # `scenario` trains with the files' wrist; frames still arrive as they are taken, since a
    # training frame is labelled with the state of the tick that delivers it.
    as_files = replace(task, training=replace(task.training, sensing="scenario"))
    trained = training_scenario(as_files, realistic)
    assert trained.sensors.rest_wrench == REST and not trained.camera.delays_frames


# --- the realistic files' models ---------------------------------------------------------------


@pytest.mark.parametrize("task_name", ["pouring", "box_grasping"])
def test_the_realistic_files_run_the_wrists_error_with_models_adapted_to_it(task_name):
    import json

    from demo.run.models import models_dir
    from detectors.taught import load_taught

    folder = REPO / "scenarios/realistic" / task_name
    for path in sorted(folder.glob("*.yaml")):
        scenario, task = load_scenario_and_task(path)
        assert scenario.sensors.rest_wrench == REST, path.name
        assert task.training.sensing == "scenario"  # what adapt teaches is the files' wrist
        assert models_dir(task.name, scenario.models) == REPO / "models/realistic" / task_name
    adapted = REPO / "models/realistic" / task_name
    base = load_taught(REPO / "models" / task_name / "taught.npz")
    taught = load_taught(adapted / "taught.npz")
    for skill, runs in base.executions.items():
        assert len(taught.executions[skill]) == len(runs) + 5  # five nominal runs added
    (entry,) = json.loads((adapted / "provenance.json").read_text())["adaptations"]
    assert entry["scenario"] == f"scenarios/realistic/{task_name}/nominal.yaml"
    assert entry["base_models"] == f"models/{task_name}" and entry["vlm"] == {"kept": True}
    # The VLM is the trained one: the wrist's error is not in its frames.
    assert (adapted / "vlm.pt").read_bytes() == (
        REPO / "models" / task_name / "vlm.pt"
    ).read_bytes()


@pytest.mark.slow
def test_a_nominal_pour_with_the_wrists_error_is_a_false_alarm_only_to_the_shipped_gmr(tmp_path):
    import json
    import subprocess
    import sys

    def false_alarms(*models):
        result = subprocess.run(
            [sys.executable, "-m", "demo", "run", "realistic/pouring/nominal.yaml", "--policy",
             "retreat", "--episodes", "1", "--json", "--no-log-frames", "--out", str(tmp_path),
             *models],
            capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        return json.loads(result.stdout)["false_alarms"]

    assert false_alarms() == 0  # the files' models, adapted to the wrist's 2-4 N at rest
    assert false_alarms("--models", "pouring") == 1  # the models of an ideal wrist
