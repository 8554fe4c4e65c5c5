"""Sensor health: the monitor judges its own inputs before its experts judge the execution.

An expert fed by a failing sensor gives a confident wrong answer: a frozen camera shows a scene
that never changes, a saturated wrist a weight that never moves. :class:`SensorHealth` checks
every observation against what a working sensor cannot do, and names the sensor and why
(:class:`SensorFault`); the monitor then makes the experts fed by that sensor abstain
(:attr:`Expert.sensors <detectors.monitor.Expert>`), so the others decide.

The checks and the bound within which each reports (ticks at the monitor's rate):

==========  ==================  =========================================================
sensor      reason              the rule, and when it reports
==========  ==================  =========================================================
camera      ``no frame``        no frame for longer than ``max_frame_age`` s (since the
                                execution began or since the last frame): at the first
                                tick past the limit
camera      ``stale frame``     a frame taken more than ``max_frame_age`` s before the
                                tick that delivers it (``Observation.frame_t``): at once
camera      ``frozen``          ``freeze_frames`` frames in a row (default 3) equal to the
                                last one, byte for byte, after the hand moved
                                ``freeze_motion`` m (default 10 mm) or turned
                                ``freeze_turn`` rad (default 0.05, 3 degrees) since the
                                image last changed, or the skill advanced
                                ``freeze_progress`` (default 0.1) since then: measured in
                                the skill's frame (``pos_rel``, ``rot_rel``) if the image
                                changed in this execution; in the base frame
                                (``Observation.tcp_pose_base``) if it last changed in an
                                earlier one, the skill's progress then not counting (an
                                image that has not changed yet in the episode, the arm out
                                of view, is no evidence): at the first frame after both; it
                                holds until a frame differs.
                                One or two repeats are no evidence: an arm at the edge of
                                the view moved up to 35 mm between changes of an 80 x 80
                                image in the development episodes.
                                Motion is compared at the frames' capture times (the
                                hand's pose at the last tick on or before each frame was
                                taken), so a camera's latency does not count as motion
wrist       ``spike``           one reading ``spike_jump`` N (default 10 N) or more away
                                from the readings before and after it, which agree within
                                half that: one tick after the spike; named for ``hold`` s
                                (``SensorFault.held``: the readings after it are sound,
                                and the experts go on judging them)
wrist       ``stuck``           a force axis reading the same value, bit for bit, on
                                ``stuck_ticks`` ticks in a row (default 3) after it had
                                varied: a noisy sensor never repeats itself, a saturated
                                or stuck one does; at the last of those ticks, held while
                                it repeats
wrist       ``off the arm's``   the gap between the wrist's force and the arm's own
            ``estimate``        estimate of it (``arm_force``: from the joint torques),
                                its per-axis median over the last ``bias_time`` s
                                (default 0.2 s) of ticks where the estimate changes at
                                most ``bias_steady`` N/s (default 20: a low-pass lags a
                                changing force), moved ``bias_force`` N (no default: the
                                simulated arm's files set 0.5 N) plus ``bias_share``
                                (default 2 %) of the force from its
                                median over the episode's first ``bias_reference`` s
                                (default 1 s) of such ticks (judged once the ticks span
                                half of ``bias_time``): at the tick it does, about
                                ``bias_time`` / 2 after the bias reached the limit; held
                                until the move falls below half of it. A bias that
                                drifts, or a clipped reading, shows in one reading; a
                                real force in both
clock       ``late tick``       a tick more than ``late_factor`` (default 3) of the
                                shortest tick interval of the execution after the one
                                before: at that tick (a report: no expert abstains)
==========  ==================  =========================================================

One sensor cannot tell a bias that grows from a force that grows; a second estimate of the
same force can. The bias check runs only where the observation carries the feature group
``arm_force`` (the simulated arm does; a user's Panda can hand in its ``O_F_ext_hat_K``'s
force) and ``bias_force`` is given (it must lie above the estimate's own error, the robot's);
otherwise a drifting wrist is judged as any force is, by the GMR (docs/faults.md).

A sensor is the same sensor from one skill execution to the next, so the checks carry their
readings over a ``reset`` (a camera frozen, or a wrist saturated, at a skill's end is so at the
next one's start, and a camera repeating an image when one execution ends is judged on the
hand's motion in the base frame in the next); only the camera's "no frame" counts from the
execution's start. A tick earlier than the last one begins a new episode and forgets every
reading. Units: s, m, rad, N.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from detectors.contracts import Observation


@dataclass(frozen=True)
class SensorFault:
    """A failing input at one tick.

    Attributes:
        sensor: ``camera``, ``wrist`` or ``clock``.
        reason: What is wrong (the rule's name in the module docstring).
        amount: How much, in ``unit`` (the age, the motion, the jump, the stuck value, the
            lateness).
        unit: ``s``, ``mm moved``, ``deg turned``, ``% of the skill`` or ``N``.
        held: The fault was found in an earlier reading and is held for a while (a spike's
            ``hold``): this tick's reading may be sound. False: this tick's reading is wrong.
    """

    sensor: str
    reason: str
    amount: float
    unit: str
    held: bool = False

    def describe(self) -> str:
        """One phrase, e.g. ``"camera frozen (hand moved 14 mm)"``."""
        return f"{self.sensor} {self.reason} ({self.amount:.3g} {self.unit})"


def describe_faults(faults: tuple[SensorFault, ...]) -> str:
    """The faults as one phrase, each sensor once."""
    seen: dict[str, SensorFault] = {}
    for fault in faults:
        seen.setdefault(fault.sensor, fault)
    return "; ".join(f.describe() for f in seen.values())


@dataclass(frozen=True)
class HealthLimits:
    """The thresholds of the checks (see the module docstring).

    Attributes:
        max_frame_age: s a camera may go without a frame, or a frame may be old; None: the
            camera's age is not checked.
        freeze_motion: m of hand motion after which an unchanged image is a frozen camera.
        freeze_turn: rad of hand rotation after which an unchanged image is a frozen camera.
        freeze_progress: skill progress after which an unchanged image is a frozen camera (a
            grasped object moves with the hand, which then does not move in its frame).
        freeze_frames: frames in a row equal to the last one before any of the three counts.
        spike_jump: N, the least jump of a wrist spike.
        stuck_ticks: ticks of a force axis repeating its value that make it stuck.
        hold: s a wrist spike keeps the wrist named (the next spikes are likely near).
        late_factor: a tick interval above this multiple of the shortest is a late tick.
        bias_force: N, the least change of the gap between the wrist's force and the arm's
            estimate of it that makes the wrist biased; None (the default): no bias check,
            since the limit must lie above the estimate's own error, which is the robot's.
        bias_share: the limit's growth with the force, a share of the estimate's magnitude.
        bias_time: s over which the gap's median is taken.
        bias_reference: s at the episode's start over which the gap's median is the
            reference.
        bias_steady: N/s, the fastest change of the arm's estimate from one tick to the next
            at which the two readings are compared.
    """

    max_frame_age: float | None = None
    freeze_motion: float = 0.01
    freeze_turn: float = 0.05
    freeze_progress: float = 0.1
    freeze_frames: int = 3
    spike_jump: float = 10.0
    stuck_ticks: int = 3
    hold: float = 0.5
    late_factor: float = 3.0
    bias_force: float | None = None
    bias_share: float = 0.02
    bias_time: float = 0.2
    bias_reference: float = 1.0
    bias_steady: float = 20.0


class SensorHealth:
    """Checks each observation's sensors (see the module docstring)."""

    def __init__(self, limits: HealthLimits = HealthLimits()) -> None:
        self.limits = limits
        self._forget()

    def reset(self) -> None:
        """A new skill execution: the camera's "no frame" counts from its first tick, and the
        hand's motion in the skill's frame from its first frame (the skill's frame is another
        object's); its motion in the base frame counts on from the image's last change."""
        self._start_t = None
        self._at_change = None
        self._execution += 1

    def _forget(self) -> None:
        """A new episode: forget every reading."""
        self._start_t: float | None = None
        self._last_t: float | None = None
        self._min_dt = math.inf
        self._frame_t: float | None = None  # capture time (s) of the latest frame
        self._frame: np.ndarray | None = None
        # (hand pose in the skill's frame, progress) when the image last changed; None until
        # it has changed in this execution
        self._at_change: tuple | None = None
        # The hand's pose in the base frame when the image last changed; None until it has
        # changed in this episode (or with no base pose given then)
        self._base_at_change: tuple | None = None
        self._frozen: SensorFault | None = None
        self._same_frames = 0  # frames in a row equal to the one before
        self._execution = 0  # skill executions begun since the episode began, less one
        # The latest ticks, to read the hand where it was when a late frame was taken
        self._recent: deque[_Tick] = deque(maxlen=_RECENT_TICKS)
        self._forces: list[np.ndarray] = []  # the last three force readings, N
        self._spike_until = -math.inf
        self._spike: SensorFault | None = None
        self._repeats = np.zeros(3, int)
        self._varied = np.zeros(3, bool)
        # (t, wrist minus arm force, N) of the steady ticks of the last bias_time s; the gap's
        # median over the episode's first bias_reference s of steady ticks, once they passed
        self._gaps: deque[tuple[float, np.ndarray]] = deque()
        self._reference: list[np.ndarray] = []  # the gaps of the episode's first steady ticks
        self._reference_t0: float | None = None
        self._gap_at_start: np.ndarray | None = None
        self._arm_before: tuple[float, np.ndarray] | None = None  # (t, arm force) last tick
        self._bias_change = 0.0  # N, how far the gap's median moved, at the last steady tick
        self._biased = False

    def check(self, obs: Observation) -> tuple[SensorFault, ...]:
        """The faults of this tick's inputs (empty: every sensor looks sound)."""
        faults: list[SensorFault] = []
        if self._last_t is not None and obs.t < self._last_t:
            self._forget()
        if self._start_t is None:
            self._start_t = obs.t
        faults += self._clock(obs.t)
        self._recent.append(
            _Tick(obs.t, self._execution, _hand_pose(obs), float(obs.progress), _base_pose(obs))
        )
        faults += self._camera(obs)
        if "force" in obs.features:
            force = np.asarray(obs.features["force"], float)
            faults += self._wrist(obs.t, force)
            if "arm_force" in obs.features and self.limits.bias_force is not None:
                faults += self._bias(obs.t, force, np.asarray(obs.features["arm_force"], float))
        return tuple(faults)

    def _clock(self, t: float) -> list[SensorFault]:
        faults = []
        if self._last_t is not None:
            dt = t - self._last_t
            if math.isfinite(self._min_dt) and dt > self.limits.late_factor * self._min_dt:
                faults.append(SensorFault("clock", "late tick", dt - self._min_dt, "s"))
            if dt > 0.0:
                self._min_dt = min(self._min_dt, dt)
        self._last_t = t
        return faults

    def _camera(self, obs: Observation) -> list[SensorFault]:
        limit = self.limits.max_frame_age
        if obs.frame is None:
            if self._frozen is not None:
                return [self._frozen]
            since = self._frame_t if self._frame_t is not None else self._start_t
            if limit is not None and obs.t - since > limit:
                return [SensorFault("camera", "no frame", obs.t - since, "s")]
            return []
        taken = obs.t if obs.frame_t is None else float(obs.frame_t)
        self._frame_t = taken
        pose, progress, base = self._when_taken(taken)
        seen = self._frame is not None
        same = seen and np.array_equal(obs.frame, self._frame)
        self._frame = obs.frame
        if seen and not same:
            # The image changed: the camera shows the hand's motion, and a frozen one is told
            # by an unchanged image from here on.
            self._frozen, self._at_change, self._same_frames = None, (pose, progress), 0
            self._base_at_change = base
        elif same:
            self._same_frames += 1
            if self._frozen is None and self._same_frames >= self.limits.freeze_frames:
                if self._at_change is not None:
                    self._frozen = self._frozen_after(self._at_change, pose, progress)
                elif self._base_at_change is not None and base is not None:
                    # The image last changed in an earlier execution: only the base frame
                    # means there what it meant then, and the progress is another skill's.
                    self._frozen = self._moved(self._base_at_change, base, _quaternion_angle)
        if self._frozen is not None:
            return [self._frozen]
        if limit is not None and obs.t - taken > limit:
            return [SensorFault("camera", "stale frame", obs.t - taken, "s")]
        return []

    def _when_taken(self, taken: float) -> tuple[tuple | None, float, tuple | None]:
        """The hand's pose in the skill's frame and the progress at the last tick of this
        execution on or before ``taken`` (s), the frame's capture time (the execution's
        earliest kept tick for a frame taken before it), and the hand's pose in the base frame
        at the last kept tick on or before ``taken``, of any execution."""
        pick = base_pick = None
        for tick in self._recent:
            if tick.t > taken + 1e-9:
                break
            base_pick = tick
            if tick.execution == self._execution:
                pick = tick
        if pick is None:
            pick = next(tick for tick in self._recent if tick.execution == self._execution)
        base = (base_pick or self._recent[0]).pose_base
        return pick.pose_rel, pick.progress, base

    def _frozen_after(
        self, at_change: tuple, pose: tuple | None, progress: float
    ) -> SensorFault | None:
        """The frozen-camera fault if the hand moved, turned, or the skill advanced enough
        since the image last changed (``at_change``: the hand's pose and the progress then)."""
        before, progress_before = at_change
        if pose is not None and before is not None:
            fault = self._moved(before, pose, _rotvec_angle)
            if fault is not None:
                return fault
        advanced = progress - progress_before
        if advanced >= self.limits.freeze_progress:
            return SensorFault("camera", "frozen", 100.0 * advanced, "% of the skill")
        return None

    def _moved(
        self, before: tuple, pose: tuple, angle: Callable[[np.ndarray, np.ndarray], float]
    ) -> SensorFault | None:
        """The frozen-camera fault if the hand moved or turned enough from ``before`` to
        ``pose`` (position m, orientation; ``angle`` the rad between two orientations)."""
        moved = float(np.linalg.norm(pose[0] - before[0]))
        if moved >= self.limits.freeze_motion:
            return SensorFault("camera", "frozen", 1000.0 * moved, "mm moved")
        turned = angle(before[1], pose[1])
        if turned >= self.limits.freeze_turn:
            return SensorFault("camera", "frozen", float(np.degrees(turned)), "deg turned")
        return None

    def _wrist(self, t: float, force: np.ndarray) -> list[SensorFault]:
        faults = []
        forces = self._forces
        if forces:
            same = force == forces[-1]
            self._varied |= ~same
            self._repeats = np.where(same, self._repeats + 1, 0)
        forces.append(force.copy())
        del forces[:-3]
        if len(forces) == 3:
            before, suspect, after = forces
            jump = float(np.linalg.norm(suspect - before))
            if (
                jump >= self.limits.spike_jump
                and np.linalg.norm(after - before) <= 0.5 * self.limits.spike_jump
            ):
                self._spike = SensorFault("wrist", "spike", jump, "N", held=True)
                self._spike_until = t + self.limits.hold
        if self._spike is not None and t <= self._spike_until + 1e-9:
            faults.append(self._spike)
        stuck = self._varied & (self._repeats + 1 >= self.limits.stuck_ticks)
        if stuck.any():
            axis = int(np.argmax(stuck))
            faults.append(SensorFault("wrist", f"stuck on {'xyz'[axis]}", float(force[axis]), "N"))
        return faults

    def _bias(self, t: float, force: np.ndarray, arm_force: np.ndarray) -> list[SensorFault]:
        """The wrist named off the arm's estimate (see the module docstring): the gap between
        the two readings, its median over the last ``bias_time`` s of steady force against its
        median over the episode's first ``bias_reference`` s of it (a constant offset between
        two calibrations is no fault).

        Steady: the estimate changed by at most ``bias_steady`` N/s since the tick before, for
        a low-pass filter lags a changing force (a 30 Hz one by 5 ms: 0.7 N at the 140 N/s of
        a box set down). A median, not a mean, so that a contact that comes and goes within a
        tick or two, which the wrist's low-pass smooths and the estimate does not, moves
        nothing. The limit grows by ``bias_share`` of the force: two force sensors agree to a
        share of what they read, not to a constant (the simulated pair to 1 % at 58 N).
        """
        limits = self.limits
        previous, self._arm_before = self._arm_before, (t, arm_force)
        if previous is None or t <= previous[0]:
            return self._bias_report()
        rate = float(np.linalg.norm(arm_force - previous[1])) / (t - previous[0])
        if rate > limits.bias_steady:
            return self._bias_report()  # the last judgement holds while the force changes
        gap = force - arm_force
        if self._gap_at_start is None:
            self._reference.append(gap)
            if self._reference_t0 is None:
                self._reference_t0 = t
            if t - self._reference_t0 >= limits.bias_reference - 1e-9:
                self._gap_at_start = np.median(self._reference, axis=0)
            return []
        gaps = self._gaps
        gaps.append((t, gap))
        while t - gaps[0][0] > limits.bias_time + 1e-9:
            gaps.popleft()
        if t - gaps[0][0] < 0.5 * limits.bias_time - 1e-9:
            # Too few steady ticks for a median (after the reference, or after the force
            # changed fast): one or two noisy readings would decide. The last judgement holds.
            return self._bias_report()
        median = np.median([g for _, g in gaps], axis=0)
        self._bias_change = float(np.linalg.norm(median - self._gap_at_start))
        limit = limits.bias_force + limits.bias_share * float(np.linalg.norm(arm_force))
        self._biased = self._bias_change >= (0.5 * limit if self._biased else limit)
        return self._bias_report()

    def _bias_report(self) -> list[SensorFault]:
        if not self._biased:
            return []
        return [SensorFault("wrist", "off the arm's estimate", self._bias_change, "N")]


_RECENT_TICKS = 64  # ticks of pose history (1.3 s at 50 Hz): a frame that late is long stale


class _Tick(NamedTuple):
    """What the camera's check keeps of a tick: its time (s), the execution it belongs to, the
    hand's pose in the skill's frame and in the base frame (None: not observed), the progress."""

    t: float
    execution: int
    pose_rel: tuple[np.ndarray, np.ndarray] | None
    progress: float
    pose_base: tuple[np.ndarray, np.ndarray] | None


def _hand_pose(obs: Observation) -> tuple[np.ndarray, np.ndarray] | None:
    """The hand's position (m) and rotation vector (rad) in the skill's frame, if observed."""
    pos, rot = obs.features.get("pos_rel"), obs.features.get("rot_rel")
    if pos is None or rot is None:
        return None
    return np.asarray(pos, float), np.asarray(rot, float)


def _base_pose(obs: Observation) -> tuple[np.ndarray, np.ndarray] | None:
    """The hand's position (m) and unit quaternion in the base frame, if observed."""
    if obs.tcp_pose_base is None:
        return None
    pos, quat = obs.tcp_pose_base
    quat = np.asarray(quat, float)
    return np.asarray(pos, float), quat / np.linalg.norm(quat)


def _rotvec_angle(before: np.ndarray, after: np.ndarray) -> float:
    """The rad between two rotation vectors measured from one reference, to first order."""
    return float(np.linalg.norm(after - before))


def _quaternion_angle(before: np.ndarray, after: np.ndarray) -> float:
    """The rad of the rotation between two unit quaternions (either component order: the dot
    product is the same; either sign: q and -q are one orientation)."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(before, after)))))
