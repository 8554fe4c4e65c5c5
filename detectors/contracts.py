"""The data that crosses the boundary between a task executor and the monitor.

Any executor (ours in ``skills/``, or a user's own) builds one :class:`Observation` per monitor
tick and hands it to :meth:`detectors.Monitor.step`, which answers with a :class:`Decision`.
Experts answer with an :class:`ExpertOutput`; an expert without input this tick abstains with
``confidence == 0``. An expert whose input has grown too old (a camera that stopped sending
frames) abstains and says so with ``details["stale"] == 1.0``; the :class:`Decision` lists such
experts in :attr:`Decision.stale`. An expert whose input lies outside what it was taught says
so in :attr:`ExpertOutput.unfamiliar` (:mod:`detectors.competence`); the :class:`Decision`
gathers them and confirms an unfamiliar setup apart from an anomaly (:attr:`Decision.state`).
The monitor also checks the sensors themselves (:mod:`detectors.sensor_health`): an expert fed
by a failing sensor abstains, and the :class:`Decision` names the fault.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from detectors.competence import Unfamiliarity

if TYPE_CHECKING:
    from detectors.sensor_health import SensorFault


@dataclass(frozen=True)
class Observation:
    """What the monitor sees at one tick.

    Attributes:
        t: Seconds since the episode began.
        skill: Id of the running skill (as in the task YAML).
        description: Natural-language description of the skill (the VLM's text input).
        progress: Skill progress in [0, 1], derived monotonically from the DMP phase ``s``.
        features: Named feature groups, e.g. ``{"pos_rel": (3,), "force": (3,)}``; SI units.
        frame: A new camera frame (H x W x 3, uint8, RGB), or ``None`` if none is due this tick.
        off_course: Feature groups whose values lie off the skill's demonstrated course by
            the executor's design this tick, e.g. ``("pos_rel", "rot_rel")`` while a resumed
            skill waits at a retreat pose before it returns to where it was interrupted. An
            expert does not judge these groups against the course (the GMR leaves out each
            modality that outputs one, and abstains if it conditions on one); the rest of the
            observation is judged as usual. Empty (the default) on the course.
        frame_t: When ``frame`` was taken (s, the clock of ``t``), for a camera whose frames
            arrive late; None: taken at ``t``. The VLM judges a frame at the progress of
            that time, and a frame older than the camera's age limit counts as none.
        tcp_pose_base: The hand's (TCP's) pose in the robot's base frame: position (3,) in m
            and orientation quaternion (4,) x, y, z, w; None: not given. The frozen-camera
            check measures the hand's motion in it when the image last changed in an earlier
            skill execution (the skill's frame of ``pos_rel`` is another object's there);
            without it that check judges within an execution only.
    """

    t: float
    skill: str
    description: str
    progress: float
    features: Mapping[str, np.ndarray]
    frame: np.ndarray | None = None
    off_course: tuple[str, ...] = ()
    frame_t: float | None = None
    tcp_pose_base: tuple[np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class ExpertOutput:
    """One expert's answer at one tick.

    Attributes:
        anomaly: The expert's prediction P (True = anomaly).
        confidence: The paper's C, in [0, 1]; 0 when the expert abstains.
        details: Diagnostic scalars, e.g. ``{"force/D_M": 2.1, "force/epsilon": 0.7}``.
        unfamiliar: The parts of the input outside what the expert was taught, this tick
            (empty: all of it familiar).
    """

    anomaly: bool
    confidence: float
    details: Mapping[str, float] = field(default_factory=dict)
    unfamiliar: tuple[Unfamiliarity, ...] = ()

    @staticmethod
    def abstain() -> ExpertOutput:
        """The answer of an expert that has nothing to judge this tick."""
        return ExpertOutput(anomaly=False, confidence=0.0, details={"abstained": 1.0})

    @staticmethod
    def stale_abstain(age: float) -> ExpertOutput:
        """The answer of an expert whose last input is ``age`` seconds old, too old to hold."""
        return ExpertOutput(
            anomaly=False,
            confidence=0.0,
            details={"abstained": 1.0, "stale": 1.0, "input_age_s": float(age)},
        )

    @staticmethod
    def sensor_abstain(fault: SensorFault) -> ExpertOutput:
        """The answer of an expert fed by a sensor failing this tick; a camera whose latest
        frame is too old makes it stale too (``details["stale"]``, the age in s)."""
        details = {"abstained": 1.0, f"sensor_fault_{fault.sensor}": 1.0}
        if fault.unit == "s" and fault.sensor == "camera":
            details |= {"stale": 1.0, "input_age_s": float(fault.amount)}
        return ExpertOutput(anomaly=False, confidence=0.0, details=details)

    @property
    def sensor_fault(self) -> bool:
        """True if the expert abstained because a sensor it reads is failing."""
        return any(k.startswith("sensor_fault_") for k in self.details)

    @property
    def stale(self) -> bool:
        """True if the expert abstained because its input is too old (``details["stale"]``)."""
        return self.details.get("stale", 0.0) > 0.0


@dataclass(frozen=True)
class Decision:
    """The monitor's fused answer at one tick.

    Attributes:
        anomaly: The decision after the majority filter (what a supervisor acts on).
        raw: The fused decision before the filter.
        confidence: Confidence of the deciding expert (or of the fused vote).
        expert: Name of the expert that decided.
        experts: Every expert's output this tick, by name.
        stale: Names of the experts that abstained because their input is too old (e.g. no
            camera frame for longer than the VLM expert's ``max_frame_age``); empty normally.
        unfamiliar: The setup is new to the monitor, after the majority filter (what a
            supervisor's ``on_unfamiliar`` acts on): an expert withheld a vote on input it was
            never taught, or no expert is left that can judge (:mod:`detectors.competence`).
        unfamiliarities: Every expert's unfamiliar parts this tick, in expert order.
        sensor_faults: The failing inputs this tick (:mod:`detectors.sensor_health`); the
            experts fed by them abstained. Empty normally.
        blind: No expert is left that can judge, because of failing sensors, after the
            majority filter (what a supervisor halts on whatever ``on_sensor_fault`` says).
    """

    anomaly: bool
    raw: bool
    confidence: float
    expert: str
    experts: Mapping[str, ExpertOutput]
    stale: tuple[str, ...] = ()
    unfamiliar: bool = False
    unfamiliarities: tuple[Unfamiliarity, ...] = ()
    sensor_faults: tuple[SensorFault, ...] = ()
    blind: bool = False

    @property
    def sensor_fault(self) -> bool:
        """True if some input is failing this tick."""
        return bool(self.sensor_faults)

    @property
    def state(self) -> str:
        """``"anomalous"``, ``"sensor_fault"``, ``"unfamiliar"`` or ``"normal"``: an anomaly
        stays an anomaly, and a failing sensor is named before what it makes look new."""
        if self.anomaly:
            return "anomalous"
        if self.sensor_faults:
            return "sensor_fault"
        return "unfamiliar" if self.unfamiliar else "normal"
