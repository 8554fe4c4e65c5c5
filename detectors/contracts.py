"""The data that crosses the boundary between a task executor and the monitor.

Any executor (ours in ``skills/``, or a user's own) builds one :class:`Observation` per monitor
tick and hands it to :meth:`detectors.Monitor.step`, which answers with a :class:`Decision`.
Experts answer with an :class:`ExpertOutput`; an expert without input this tick abstains with
``confidence == 0``. An expert whose input has grown too old (a camera that stopped sending
frames) abstains and says so with ``details["stale"] == 1.0``; the :class:`Decision` lists such
experts in :attr:`Decision.stale`. An expert whose input lies outside what it was taught says
so in :attr:`ExpertOutput.unfamiliar` (:mod:`detectors.competence`); the :class:`Decision`
gathers them and confirms an unfamiliar setup apart from an anomaly (:attr:`Decision.state`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from detectors.competence import Unfamiliarity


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
    """

    t: float
    skill: str
    description: str
    progress: float
    features: Mapping[str, np.ndarray]
    frame: np.ndarray | None = None
    off_course: tuple[str, ...] = ()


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
    """

    anomaly: bool
    raw: bool
    confidence: float
    expert: str
    experts: Mapping[str, ExpertOutput]
    stale: tuple[str, ...] = ()
    unfamiliar: bool = False
    unfamiliarities: tuple[Unfamiliarity, ...] = ()

    @property
    def state(self) -> str:
        """``"anomalous"``, ``"unfamiliar"`` or ``"normal"``: an anomaly stays an anomaly."""
        if self.anomaly:
            return "anomalous"
        return "unfamiliar" if self.unfamiliar else "normal"
