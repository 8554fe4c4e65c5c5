"""The monitor's tick: when one is due, what it observes, and the monitor's judgement.

A tick is due every ``control_steps_per_tick`` control steps. A tick runs, in this order: the
pre-tick hooks (the world: timed anomalies), the features and the hand's pose in the base
frame (and a camera frame when the camera is due: on the first tick at least
``camera_period`` s after the last frame; from a camera whose frames arrive after a latency,
also one that arrived since the last tick), the monitor's step on the
:class:`~detectors.contracts.Observation`, the post-tick hooks (recorders).

``force_change``'s reference is the force read on the first tick of a try that begins at the
skill's start (progress 0); a try resumed mid-skill keeps the reference of the try it resumes.
The sensor is read on ticks only, so the reference is a reading like every other; one that the
monitor names wrong (a stuck wrist axis, :attr:`~detectors.contracts.Decision.sensor_faults`)
is replaced by the latest sound reading (or read again at the next tick), since every
``force_change`` and the held weight of the try would carry its error.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Protocol

import numpy as np

from detectors.contracts import Decision, Observation
from detectors.sensor_health import HealthLimits
from skills.execution.reports import Phase, Tick
from skills.execution.settings import ExecutorSettings
from skills.features import compute_features
from skills.library import SkillDefinition
from skills.robot import Robot

# Ticks without a wrist fault after which a reading counts as sound: a stuck axis is named only
# after this many ticks of it, so the readings before are not known sound until then.
CONFIRM_TICKS = HealthLimits().stuck_ticks


class MonitorLike(Protocol):
    """What the executor needs of :class:`detectors.Monitor`."""

    def reset(self, skill: str) -> None: ...

    def step(self, observation: Observation) -> Decision: ...


class MonitorTicker:
    """Counts control steps, ticks the monitor when due and labels the ticks.

    Args:
        robot: The robot observed.
        monitor: The anomaly monitor, or None to run unmonitored (ticks without a decision).
        settings: ``control_steps_per_tick``, ``camera_period`` and the hooks.

    Attributes:
        steps_per_tick: Control steps per monitor tick.
        index: Ticks made so far.
        execution: Monitored skill executions begun (:meth:`begin_execution`).
        attempt: The running skill's try (0: the first), set by the retry loop.
        last_decision: The last tick's decision (None unmonitored or before the first).
        off_course: Feature groups the monitor is told not to judge against the course.
    """

    def __init__(
        self, robot: Robot, monitor: MonitorLike | None, settings: ExecutorSettings
    ) -> None:
        self.steps_per_tick = int(settings.control_steps_per_tick)
        if self.steps_per_tick < 1 or self.steps_per_tick != settings.control_steps_per_tick:
            raise ValueError(
                "control_steps_per_tick must be a whole number >= 1, got "
                f"{settings.control_steps_per_tick}"
            )
        self.robot = robot
        self.monitor = monitor
        self.settings = settings
        self.index = 0
        self.execution = 0
        self.attempt = 0
        self.last_decision: Decision | None = None
        self.off_course: tuple[str, ...] = ()
        self._steps = 0
        self._next_frame_t = 0.0
        # What a robot with a sensor layer offers beyond the protocol (robots.faults): its
        # frames' capture times, the frames that arrived between frames taken, and the ticks a
        # late-tick fault holds back.
        self._frame_time = getattr(robot, "frame_time", None)
        self._poll_frame = getattr(robot, "poll_frame", None)
        self._tick_delayed = getattr(robot, "tick_delayed", None)
        # Per skill, the wrist force when its current try began at progress 0 (N, base frame).
        self._force_at_start: dict[str, np.ndarray] = {}
        # The latest wrist force known sound (N, base frame), and the readings since, not yet
        # known to be (sound once CONFIRM_TICKS more ticks named no wrist fault).
        self._last_sound_force: np.ndarray | None = None
        self._unconfirmed: deque[np.ndarray] = deque(maxlen=CONFIRM_TICKS)

    def begin_execution(self, skill: SkillDefinition) -> None:
        """Start a new monitored execution of ``skill`` (the filter and expert state reset)."""
        if self.monitor is not None:
            self.monitor.reset(skill.id)
        self.execution += 1

    def forget_force_reference(self, skill: SkillDefinition) -> None:
        """A try from the skill's start: its first tick takes ``force_change``'s reference."""
        self._force_at_start.pop(skill.id, None)

    @contextmanager
    def holding_off_course(self, groups: tuple[str, ...]) -> Iterator[None]:
        """Mark the feature groups ``groups`` off the course for the ticks within."""
        self.off_course = groups
        try:
            yield
        finally:
            self.off_course = ()

    def count_step(self) -> bool:
        """Count one control step; True when a tick is due after it."""
        self._steps += 1
        return self._steps % self.steps_per_tick == 0

    def tick(
        self, skill: SkillDefinition, progress: float, phase: Phase, q_ref: np.ndarray
    ) -> Tick:
        """One monitor tick of ``skill`` at ``progress`` in ``phase`` (see the module docstring);
        ``q_ref`` the reference orientation of ``rot_rel``."""
        robot, settings = self.robot, self.settings
        t = robot.time()
        for hook in settings.hooks_pre:
            hook(skill.id, progress)
        frame = frame_t = None
        if settings.camera_period is not None:
            if t + 1e-9 >= self._next_frame_t:
                frame = robot.render()
                self._next_frame_t = t + settings.camera_period
            elif self._poll_frame is not None:
                # A frame on its way when the last one was taken reaches the monitor as it
                # arrives, not with the next one.
                frame = self._poll_frame()
            # A camera that timestamps its frames (robots.faults: a late one) says when this
            # one was taken; otherwise it was taken now.
            taken = self._frame_time
            frame_t = taken() if frame is not None and taken is not None else None
        fresh_reference = skill.id not in self._force_at_start
        observation = Observation(
            t=t,
            skill=skill.id,
            description=skill.description,
            progress=float(progress),
            features=self._features(skill, q_ref, progress),
            frame=frame,
            off_course=self.off_course,
            frame_t=None if frame_t == t else frame_t,
            tcp_pose_base=robot.tcp_pose(),
        )
        decision = self.last_decision
        if self.monitor is not None and not self._held_back(t):
            decision = self.monitor.step(observation)
            wrong = [f for f in decision.sensor_faults if f.sensor == "wrist" and not f.held]
            if fresh_reference and wrong:
                self._replace_reference(skill)
            elif wrong:
                self._unconfirmed.clear()  # the readings before it may have been wrong too
            else:
                self._confirm(observation.features["force"])
        self.last_decision = decision
        tick = Tick(
            self.index,
            t,
            skill.id,
            float(progress),
            phase,
            observation,
            decision,
            self.attempt,
            self.execution,
        )
        self.index += 1
        for hook in settings.hooks_post:
            hook(tick)
        return tick

    def _confirm(self, force: np.ndarray) -> None:
        """Keep ``force`` as a candidate: it counts as sound once :data:`CONFIRM_TICKS` later
        ticks passed without a wrist fault (a stuck axis is named only after that many)."""
        if len(self._unconfirmed) == self._unconfirmed.maxlen:
            self._last_sound_force = self._unconfirmed[0]
        self._unconfirmed.append(force.copy())

    def _replace_reference(self, skill: SkillDefinition) -> None:
        """A reference read from a wrist the monitor named wrong: the last sound reading
        stands for it (the held weight does not change across a skill boundary), or, with none
        yet, the next tick reads it again."""
        if self._last_sound_force is not None:
            self._force_at_start[skill.id] = self._last_sound_force.copy()
        else:
            self._force_at_start.pop(skill.id, None)

    def _held_back(self, t: float) -> bool:
        """Whether the monitor's step is held back at ``t`` (a late tick, robots.faults): the
        last decision stands until it runs again."""
        delayed = self._tick_delayed
        return delayed is not None and delayed(t)

    def _features(
        self, skill: SkillDefinition, q_ref: np.ndarray, progress: float
    ) -> dict[str, np.ndarray]:
        """The tick's feature groups; the first tick of a try from the skill's start sets the
        reference of ``force_change``."""
        start = self._force_at_start.get(skill.id)
        features = compute_features(self.robot, skill.features_frame, q_ref, progress, start)
        if start is None:
            self._force_at_start[skill.id] = features["force"].copy()
        return features
