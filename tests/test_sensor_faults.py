"""Sensor faults: the fault layer makes sensors fail as a scenario says, and the monitor names
each failing input within its stated bound while the experts it feeds abstain.

Synthetic streams at a 50 Hz monitor and a 12.5 Hz camera (the shipped pouring rates), a hand
moving 2 cm/s; the fault layer on the fake robot. No simulation.
"""

from pathlib import Path

import numpy as np
import pytest

from detectors import ExpertOutput, Monitor, Observation
from detectors.sensor_health import HealthLimits, SensorHealth
from robots.faults import (
    CameraDelayConfig,
    CameraDropConfig,
    CameraFreezeConfig,
    FaultySensors,
    LateTickConfig,
    WrenchSaturationConfig,
    WrenchSpikesConfig,
    draw_faults,
)
from skills.fake_robot import FakeRobot

REPO = Path(__file__).resolve().parents[1]

TICK = 0.02  # s, 50 Hz monitor
FRAME_EVERY = 4  # ticks per camera frame: 12.5 Hz
MAX_AGE = 3 * FRAME_EVERY * TICK  # s, three camera periods
SPEED = 0.02  # m/s, the hand's speed


def stream(n, *, frame=None, force=None, frame_t=None, skip=()):
    """Observations of a hand moving at SPEED; ``frame(i)``, ``force(i)`` and ``frame_t(i)``
    override tick i's frame (None: none), force and capture time; ticks in ``skip`` missing."""
    rng = np.random.default_rng(0)
    for i in range(n):
        if i in skip:
            continue
        t = i * TICK
        image = rng.integers(0, 255, (8, 8, 3), dtype=np.uint8) if i % FRAME_EVERY == 0 else None
        if frame is not None:
            image = frame(i, image)
        f = np.array([0.0, 0.0, -3.0]) + rng.normal(0.0, 0.1, 3)
        if force is not None:
            f = force(i, f)
        yield Observation(
            t=t,
            skill="pour",
            description="pour",
            progress=min(1.0, t / 10.0),
            features={
                "pos_rel": np.array([SPEED * t, 0.0, 0.0]),
                "rot_rel": np.zeros(3),
                "force": f,
            },
            frame=image,
            frame_t=None if frame_t is None else frame_t(i, t),
        )


def frozen_from(tick):
    """A ``frame`` override of :func:`stream`: from ``tick`` on, the first image again."""
    kept = {}

    def freeze(i, image):
        if image is None or i < tick:
            return image
        return kept.setdefault("image", image)

    return freeze


def first_report(observations, sensor, limits=HealthLimits(max_frame_age=MAX_AGE)):
    """(t of the first tick naming ``sensor``, the fault) or (None, None)."""
    health = SensorHealth(limits)
    for obs in observations:
        for fault in health.check(obs):
            if fault.sensor == sensor:
                return obs.t, fault
    return None, None


def test_sound_sensors_are_never_named_failing():
    health = SensorHealth(HealthLimits(max_frame_age=MAX_AGE))
    assert all(not health.check(obs) for obs in stream(500))


def test_frames_stopping_are_named_once_older_than_three_camera_periods():
    lost_from = 100  # tick of the first frame lost (t = 2.0 s)
    t, fault = first_report(
        stream(300, frame=lambda i, im: None if i >= lost_from else im), "camera"
    )
    # The last frame came at tick 96 (1.92 s): the first tick past 0.24 s after it.
    assert fault.reason == "no frame"
    assert 1.92 + MAX_AGE <= t + 1e-9 <= 1.92 + MAX_AGE + TICK + 2e-9
    assert fault.amount > MAX_AGE


def test_a_late_frame_is_named_stale_at_once():
    late = 0.4  # s
    t, fault = first_report(stream(300, frame_t=lambda i, t: t - late if i >= 100 else t), "camera")
    assert fault.reason == "stale frame"
    assert t == pytest.approx(2.0, abs=1e-9)  # the first late frame, tick 100
    assert fault.amount == pytest.approx(late)


def test_a_frozen_camera_is_named_once_the_hand_moved_10_mm():
    t, fault = first_report(stream(400, frame=frozen_from(100)), "camera")
    assert fault.reason == "frozen"
    # Frozen from 2.0 s; at 2 cm/s the hand moves 10 mm in 0.5 s, and the frame after that
    # (every 0.08 s) names it.
    assert 2.5 <= t <= 2.5 + FRAME_EVERY * TICK + 1e-9
    assert fault.amount >= 10.0  # mm


def test_a_late_camera_is_judged_where_the_hand_was_when_each_frame_was_taken():
    # Frames every 4 ticks, each arriving 2 ticks (40 ms) after it was taken. The hand rests
    # until 0.88 s and moves 12 mm in the 40 ms the frame taken then is on its way; the scene
    # looks the same in the frames taken at 0.80 and 0.88 s and changes from 0.96 s on.
    rng = np.random.default_rng(1)
    images = {k: rng.integers(0, 255, (8, 8, 3), dtype=np.uint8) for k in range(0, 80, 4)}
    images[44] = images[40]  # the same scene, taken before the hand moved

    def hand(t):  # m along x: 12 mm over 0.88-0.92 s, then 2 cm/s
        return 0.0 if t < 0.88 else min(0.012, 0.3 * (t - 0.88)) + max(0.0, SPEED * (t - 0.92))

    def observations(late_ticks):
        for i in range(80):
            t, taken = i * TICK, i - late_ticks
            frame = images.get(taken) if taken >= 0 else None
            yield Observation(
                t=t,
                skill="approach",
                description="approach",
                progress=min(1.0, t / 10.0),
                features={"pos_rel": np.array([hand(t), 0.0, 0.0]), "rot_rel": np.zeros(3)},
                frame=frame,
                frame_t=None if frame is None else taken * TICK,
            )

    one_repeat = HealthLimits(max_frame_age=MAX_AGE, freeze_frames=1)  # the rule on one frame
    assert first_report(observations(2), "camera", one_repeat) == (None, None)

    # Without the capture times the 12 mm would count against the late frame: a frozen camera.
    def delivery_times(stream):
        for obs in stream:
            yield Observation(**{**vars(obs), "frame_t": None})

    t, fault = first_report(delivery_times(observations(2)), "camera", one_repeat)
    assert fault.reason == "frozen" and fault.amount >= 10.0 and t == pytest.approx(46 * TICK)


def test_two_repeated_frames_while_the_arm_moves_are_no_frozen_camera_three_are():
    # An arm entering the view changes an 80 x 80 image now and then: the image changes at
    # 2.0 s, then repeats for two frames (0.16 s) while the hand moves at 0.2 m/s, 32 mm.
    rng = np.random.default_rng(2)
    fresh = {k: rng.integers(0, 255, (8, 8, 3), dtype=np.uint8) for k in range(0, 400, 4)}

    def edge_of_view(repeats):
        def frame(i, image):
            if image is None:
                return None
            return fresh[100] if 100 < i <= 100 + FRAME_EVERY * repeats else fresh[i]

        return frame

    def fast(observations):  # the hand 10 times faster than the stream's
        for obs in observations:
            features = dict(obs.features, pos_rel=10.0 * obs.features["pos_rel"])
            yield Observation(**{**vars(obs), "features": features})

    assert first_report(fast(stream(300, frame=edge_of_view(2))), "camera") == (None, None)
    t, fault = first_report(fast(stream(300, frame=edge_of_view(3))), "camera")
    assert fault.reason == "frozen" and fault.amount >= 10.0  # mm
    assert t == pytest.approx((100 + 3 * FRAME_EVERY) * TICK)  # at the third repeat


def test_an_image_unchanged_while_the_hand_rests_is_not_a_fault():
    still = np.zeros((8, 8, 3), np.uint8)
    health = SensorHealth(HealthLimits(max_frame_age=MAX_AGE))
    for obs in stream(300, frame=lambda i, im: None if im is None else still):
        features = dict(obs.features, pos_rel=np.zeros(3))
        assert not health.check(Observation(**{**vars(obs), "features": features}))


BOUNDARY = 100  # tick at which the second skill execution begins (2.0 s)
TURN_RATE = np.radians(6.0)  # rad/s, the hand turning about the base z axis


def two_executions(n, *, hand, frame, progress_rate=0.1):
    """(tick, observation) of two skill executions, the second from BOUNDARY on: the hand at
    ``hand(t) = (x, angle)``, m along the base x axis and rad turned about its z axis, and
    tick i's image ``frame(i, image)`` (None: none). Each execution measures ``pos_rel`` and
    ``rot_rel`` from its own object and reference (the second's 0.3 m and 0.5 rad further on)
    and its progress from 0 at ``progress_rate`` per second."""
    rng = np.random.default_rng(3)
    for i in range(n):
        t = i * TICK
        image = rng.integers(0, 255, (8, 8, 3), dtype=np.uint8) if i % FRAME_EVERY == 0 else None
        second = i >= BOUNDARY
        x, angle = hand(t)
        quaternion = np.array([0.0, 0.0, np.sin(angle / 2.0), np.cos(angle / 2.0)])  # x, y, z, w
        yield (
            i,
            Observation(
                t=t,
                skill="place" if second else "carry",
                description="",
                progress=min(1.0, progress_rate * (t - BOUNDARY * TICK if second else t)),
                features={
                    "pos_rel": np.array([x - (0.3 if second else 0.0), 0.0, 0.0]),
                    "rot_rel": np.array([0.0, 0.0, angle - (0.5 if second else 0.0)]),
                    "force": np.array([0.0, 0.0, -3.0]) + rng.normal(0.0, 0.1, 3),
                },
                frame=frame(i, image),
                tcp_pose_base=(np.array([0.4 + x, 0.0, 0.3]), quaternion),
            ),
        )


def camera_reports(ticks, limits=HealthLimits(max_frame_age=MAX_AGE)):
    """(t, fault) of each camera fault, the health reset as the second execution begins."""
    health = SensorHealth(limits)
    reports = []
    for i, obs in ticks:
        if i == BOUNDARY:
            health.reset()
        reports += [(obs.t, f) for f in health.check(obs) if f.sensor == "camera"]
    return reports


def frozen_before(tick):
    """A ``frame`` override: from ``tick`` on, the last image before it (a camera_freeze)."""
    kept = {}

    def freeze(i, image):
        if image is not None and i < tick:
            kept["image"] = image
        return image if image is None or i < tick else kept["image"]

    return freeze


@pytest.mark.parametrize(
    "hand,unit,named_after",
    [
        # 10 mm at 2 cm/s; 0.05 rad (2.9 degrees) at 6 degrees/s
        (lambda t: (SPEED * t, 0.0), "mm moved", 0.01 / SPEED),
        (lambda t: (0.0, TURN_RATE * t), "deg turned", 0.05 / TURN_RATE),
    ],
    ids=["moving", "turning"],
)
def test_a_camera_frozen_before_a_skill_boundary_is_named_in_the_next_execution(
    hand, unit, named_after
):
    # Frozen at 1.7 s, 0.3 s before the next skill begins: the image taken at 1.68 s repeats
    # from 1.76 s on, and by 2.0 s the hand has moved 6.4 mm (turned 1.9 degrees) since, too
    # little to name it. It goes on in the next execution, whose frames and progress are its
    # own: named at the first frame after 10 mm (3 degrees) past 1.68 s, in the base frame.
    reports = camera_reports(two_executions(300, hand=hand, frame=frozen_before(85)))
    t, fault = reports[0]
    assert fault.reason == "frozen" and fault.unit == unit
    assert 1.68 + named_after <= t <= 1.68 + named_after + FRAME_EVERY * TICK + 1e-9
    assert all(f.reason == "frozen" for _, f in reports)  # held: the image never changes
    assert reports[-1][0] == pytest.approx(299 * TICK)

    # Without the hand's pose in the base frame, nothing measures the motion across the
    # boundary: the image has not changed in this execution, no evidence.
    def without_base_pose(ticks):
        for i, obs in ticks:
            yield i, Observation(**{**vars(obs), "tcp_pose_base": None})

    assert not camera_reports(
        without_base_pose(two_executions(300, hand=hand, frame=frozen_before(85)))
    )


def test_a_sound_camera_still_at_a_boundary_while_the_hand_rests_is_not_frozen():
    # The hand moves 2 cm/s until the next skill begins at 2.0 s and rests from then on (a
    # grasp closing), its position jittering 0.1 mm; the image changes until then and repeats
    # for the next 4 s, while that skill's progress advances 0.4 and its pos_rel and rot_rel
    # read 0.3 m and 0.5 rad off the last execution's (another object and reference).
    jitter = np.random.default_rng(4).normal(0.0, 1e-4, 300)

    def resting_from_2_s(t):
        return SPEED * min(t, 2.0) + jitter[round(t / TICK)], 0.0

    reports = camera_reports(
        two_executions(300, hand=resting_from_2_s, frame=frozen_before(BOUNDARY))
    )
    assert reports == []


def test_a_wrist_spike_is_named_one_tick_later_and_held_half_a_second():
    spike_at = 150

    def spike(i, f):
        return f + np.array([30.0, 0.0, 0.0]) if i == spike_at else f

    health = SensorHealth(HealthLimits(max_frame_age=MAX_AGE))
    named = [obs.t for obs in stream(300, force=spike) if health.check(obs)]
    assert named[0] == pytest.approx((spike_at + 1) * TICK)
    assert named[-1] == pytest.approx((spike_at + 1) * TICK + 0.5, abs=TICK + 1e-9)


def test_a_force_step_is_not_a_spike():
    t, _ = first_report(
        stream(300, force=lambda i, f: f + (np.array([0.0, 0.0, -20.0]) if i >= 150 else 0.0)),
        "wrist",
    )
    assert t is None


def test_a_saturated_axis_is_named_after_three_equal_readings():
    def clip(i, f):
        return np.clip(f, -2.0, 2.0) if i >= 100 else f

    t, fault = first_report(stream(300, force=clip), "wrist")
    assert fault.reason == "stuck on z"
    assert fault.amount == -2.0
    assert t == pytest.approx(102 * TICK)


def test_a_late_tick_is_named_at_the_first_tick_after_the_gap():
    t, fault = first_report(stream(300, skip=range(100, 115)), "clock")
    assert t == pytest.approx(115 * TICK)
    assert fault.amount == pytest.approx(15 * TICK)  # s late


class Constant:
    """An expert that always answers the same, fed by ``sensors``."""

    def __init__(self, name, sensors, anomaly=False, confidence=0.9):
        self.name, self.sensors = name, sensors
        self.out = ExpertOutput(anomaly, confidence)
        self.steps = 0

    def reset(self, skill):
        pass

    def step(self, obs):
        self.steps += 1
        return self.out


def test_the_expert_of_a_failing_sensor_abstains_unseen_and_the_others_decide():
    vlm = Constant("vlm", ("camera",), anomaly=True)
    gmr = Constant("gmr", ("wrist",))
    monitor = Monitor({"vlm": vlm, "gmr": gmr}, window=1, health=HealthLimits(MAX_AGE))
    observations = list(stream(300, frame=lambda i, im: None if i >= 100 else im))
    decisions = [monitor.step(o) for o in observations]
    faulted = [d for d in decisions if d.sensor_faults]
    assert faulted and all(d.state == "sensor_fault" for d in faulted)
    assert all(d.experts["vlm"].confidence == 0.0 for d in faulted)
    assert all(d.expert == "gmr" and not d.anomaly and not d.blind for d in faulted)
    assert vlm.steps == len(observations) - len(faulted)  # never shown a failing input


def test_no_expert_left_is_confirmed_blind():
    monitor = Monitor(
        {"vlm": Constant("vlm", ("camera",)), "gmr": Constant("gmr", ("wrist",))},
        window=8,
        health=HealthLimits(MAX_AGE),
    )

    def clip(i, f):
        return np.clip(f, -2.0, 2.0) if i >= 100 else f

    blind = [
        o.t
        for o in stream(300, frame=lambda i, im: None if i >= 100 else im, force=clip)
        if monitor.step(o).blind
    ]
    # The wrist is named at 2.08 s, the camera 0.24 s after its last frame (1.92 s): blind
    # from the camera's report, confirmed on the fifth of 8 ticks.
    camera_named = next(o.t for o in stream(300) if o.t + 1e-9 >= 1.92 + MAX_AGE)
    assert camera_named + 4 * TICK - 1e-9 <= blind[0] <= camera_named + 5 * TICK + 1e-9


# --- the fault layer ---------------------------------------------------------------------


def faulty(*configs, seed=0, frames=True):
    robot = FakeRobot()
    if frames:
        robot.render = lambda: np.full((4, 4, 3), int(robot.time() * 100) % 255, np.uint8)
    rng = np.random.default_rng(seed)
    return robot, FaultySensors(robot, draw_faults(configs, rng), rng)


def run_for(robot, seconds):
    for _ in range(round(seconds / robot.control_period)):
        robot.step()


def test_faults_are_drawn_in_their_ranges_and_reproducibly():
    configs = (CameraDropConfig(onset=(3.0, 8.0), duration=(1.0, 3.0)), LateTickConfig())
    a = draw_faults(configs, np.random.default_rng(7))
    b = draw_faults(configs, np.random.default_rng(7))
    assert [(f.start, f.end) for f in a] == [(f.start, f.end) for f in b]
    assert 3.0 <= a[0].start <= 8.0 and 1.0 <= a[0].end - a[0].start <= 3.0
    assert a[1].params["delay"] == pytest.approx(a[1].end - a[1].start)
    assert a[0].sensor == "camera" and a[1].sensor == "clock"


def test_a_dropped_camera_delivers_nothing_in_its_window_only():
    robot, sensors = faulty(CameraDropConfig(onset=1.0, duration=1.0))
    run_for(robot, 0.5)
    assert sensors.render() is not None and not sensors.active()
    run_for(robot, 1.0)
    assert sensors.render() is None and [f.type for f in sensors.active()] == ["camera_drop"]
    run_for(robot, 1.0)
    assert sensors.render() is not None


def test_a_frozen_camera_repeats_its_last_image_with_fresh_timestamps():
    robot, sensors = faulty(CameraFreezeConfig(onset=1.0, duration=1.0))
    run_for(robot, 0.9)
    last = sensors.render()
    run_for(robot, 0.3)
    assert np.array_equal(sensors.render(), last) and sensors.frame_time() == robot.time()
    run_for(robot, 1.0)
    assert not np.array_equal(sensors.render(), last)


def test_a_delayed_frame_arrives_late_with_its_capture_time():
    robot, sensors = faulty(CameraDelayConfig(onset=1.0, duration=5.0, latency=0.3, jitter=0.0))
    run_for(robot, 1.1)
    assert sensors.render() is None  # taken at 1.1 s, due at 1.4 s
    run_for(robot, 0.35)
    frame = sensors.render()
    assert frame is not None and sensors.frame_time() == pytest.approx(1.1, abs=1e-9)


def test_wrench_spikes_show_once_each_and_saturation_clips():
    robot, sensors = faulty(
        WrenchSpikesConfig(onset=0.0, duration=10.0, rate_hz=2.0, magnitude=30.0), frames=False
    )
    spiked, read_at = [], []
    for _ in range(500):  # 10 s at 50 Hz
        run_for(robot, TICK)
        read_at.append(robot.time())
        spiked.append(np.linalg.norm(sensors.wrench()[:3] - robot.wrench()[:3]) > 1.0)
    # A reading shows a spike exactly when one fell since the reading before it.
    times = sensors._spikes[sensors.faults[0]]
    edges = np.concatenate(([-np.inf], read_at[:-1]))
    expected = [
        bool(((times > a) & (times <= b)).any()) for a, b in zip(edges, read_at, strict=True)
    ]
    assert spiked == expected and any(spiked)
    robot, sensors = faulty(WrenchSaturationConfig(onset=0.0, duration=1.0, limit=1.5))
    robot._f_ext = np.array([0.0, 4.0, -9.0])
    assert np.allclose(sensors.wrench()[:3], [0.0, 1.5, -1.5])


def test_a_late_tick_holds_the_monitor_back_in_its_window():
    robot, sensors = faulty(LateTickConfig(onset=1.0, delay=0.3))
    assert not sensors.tick_delayed(0.99)
    assert sensors.tick_delayed(1.0) and sensors.tick_delayed(1.29)
    assert not sensors.tick_delayed(1.3)


# --- in the loop ---------------------------------------------------------------------------


@pytest.mark.needs_models
def test_a_frozen_camera_in_a_pour_is_logged_named_and_does_not_stop_it(tmp_path):
    """Half a second of frozen camera during the approach (the hand moves 10 cm/s there): the
    log marks the fault's window, the monitor names the camera within it, the GMR decides."""
    from demo.run.rollout import Harness, build_rollout, load_inputs

    path = tmp_path / "frozen.yaml"
    path.write_text(
        "extends: " + str(REPO / "scenarios/pouring/nominal.yaml") + "\n"
        "faults:\n  - type: camera_freeze\n    onset: 0.5\n    duration: 0.5\n"
    )
    inputs = load_inputs(path)
    with build_rollout(
        inputs.scenario, inputs.task, inputs.models, 0, harness=Harness(time_limit=1.5)
    ) as rollout:
        outcome = rollout.run()
        log = rollout.recorder.arrays()
    t = log["t"]
    truth = log["fault/camera"] > 0.5
    assert t[truth][0] == pytest.approx(0.5, abs=0.02) and t[truth][-1] < 1.0
    named = t[log["sensor_fault/camera"] > 0.5]
    assert 0.5 <= named[0] <= 0.9  # within the window, once the hand moved 10 mm
    assert (log["vlm/confidence"][log["sensor_fault/camera"] > 0.5] == 0.0).all()
    assert outcome.status == "timeout" and not log["moe/anomaly"].any()


def test_a_frozen_camera_is_named_when_the_skill_advances_with_a_grasped_object():
    """The box moves with the hand: the hand rests in the box's frame, the skill goes on."""
    health = SensorHealth(HealthLimits(max_frame_age=MAX_AGE))
    reports = []
    for obs in stream(400, frame=frozen_from(100)):
        held = dict(obs.features, pos_rel=np.zeros(3))
        reports += [
            (obs.t, f) for f in health.check(Observation(**{**vars(obs), "features": held}))
        ]
    t, fault = reports[0]
    # Progress runs at 0.1 per second here: a tenth of the skill after the freeze at 2.0 s.
    assert fault.reason == "frozen" and fault.unit == "% of the skill"
    assert 2.9 <= t <= 3.0 + FRAME_EVERY * TICK + 1e-9


def test_a_spike_is_named_but_the_sound_readings_after_it_are_still_judged():
    gmr = Constant("gmr", ("wrist",))
    monitor = Monitor({"gmr": gmr}, window=1, health=HealthLimits(MAX_AGE))

    def spike(i, f):
        return f + np.array([30.0, 0.0, 0.0]) if i == 150 else f

    decisions = [monitor.step(o) for o in stream(200, force=spike)]
    named = [d for d in decisions if d.sensor_faults]
    assert named and all(d.sensor_faults[0].reason == "spike" for d in named)
    assert all(d.experts["gmr"].confidence == 0.9 for d in decisions)  # never silenced
    assert gmr.steps == 200
