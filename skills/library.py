"""Skill definitions: what a task YAML says about each skill.

A task file (``scenarios/tasks/*.yaml``) lists its skills in execution order. Each skill names
the object frame its motion is expressed in, its impedance gains, its scripted reference motion
(keyframes in the object frame), the VLM's expected states as a function of progress (the
paper's g(s)), the GMR feature spec and the supervisor's retreat pose.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from detectors import ExpectedStates, GMRSpec
from skills.keyframes import quat_from_rpy

VLMState = Literal["pre", "effect", "unsatisfied"]


@dataclass(frozen=True)
class Keyframe:
    """A pose in the skill's object frame, reached ``t`` seconds after the skill starts."""

    t: float = field(metadata={"min": 0.0, "exclusive_min": True, "doc": "s from skill start"})
    position: tuple[float, float, float] = field(metadata={"doc": "m, object frame"})
    rpy_deg: tuple[float, float, float] = field(
        default=(180.0, 0.0, 0.0), metadata={"doc": "fixed-axis roll, pitch, yaw, deg"}
    )

    def quaternion(self) -> np.ndarray:
        return quat_from_rpy(np.radians(self.rpy_deg))


@dataclass(frozen=True)
class RelativePose:
    """A pose in an object frame (e.g. the supervisor's retreat target)."""

    position: tuple[float, float, float] = field(metadata={"doc": "m, object frame"})
    rpy_deg: tuple[float, float, float] = (180.0, 0.0, 0.0)

    def quaternion(self) -> np.ndarray:
        return quat_from_rpy(np.radians(self.rpy_deg))


@dataclass(frozen=True)
class ExpectedState:
    """The VLM states expected while progress lies in ``[start, end)`` (two in a transition)."""

    start: float = field(metadata={"min": 0.0, "max": 1.0})
    end: float = field(metadata={"min": 0.0, "max": 1.0})
    states: tuple[VLMState, ...] = field(metadata={"doc": "1 or 2 of pre, effect, unsatisfied"})

    def __post_init__(self) -> None:
        if self.end <= self.start:
            raise ValueError(f"end ({self.end}) must be greater than start ({self.start})")
        if not 1 <= len(self.states) <= 2:
            raise ValueError(f"states must hold one or two states, got {list(self.states)}")


@dataclass(frozen=True)
class GMRFeatures:
    """Which feature groups the GMR expert conditions on and which it predicts, by modality."""

    inputs: tuple[str, ...] = field(metadata={"doc": "feature groups regressed on"})
    outputs: Mapping[str, tuple[str, ...]] = field(
        metadata={"doc": "modality -> feature groups, e.g. {force: [force]}"}
    )
    n_components: int = field(default=10, metadata={"min": 1, "max": 50})
    reg_covar: float = field(default=1e-6, metadata={"min": 0.0, "exclusive_min": True})
    noise: Mapping[str, float] = field(
        default_factory=dict,
        metadata={"doc": "per group, the std (m, rad, N) no component may be below"},
    )
    min_threshold: float = field(
        default=0.0, metadata={"min": 0.0, "doc": "lower bound on every D_max (0: the paper's)"}
    )
    context: tuple[str, ...] = field(
        default=(),
        metadata={
            "doc": "modalities that measure what the skill is handed (the held weight, where "
            "the object stands), judged on its first tick: out of the taught range there and "
            "unlike every taught anomaly, the setup is unfamiliar (detectors.competence)",
        },
    )

    def __post_init__(self) -> None:
        unknown = sorted(set(self.context) - set(self.outputs))
        if unknown:
            raise ValueError(
                f"context: modalities {unknown} are not among the outputs {sorted(self.outputs)}"
            )


@dataclass(frozen=True)
class SkillDefinition:
    """One skill of a task, in execution order."""

    id: str
    description: str = field(metadata={"doc": "natural-language text given to the VLM"})
    object: str = field(metadata={"doc": "frame the motion is planned in, e.g. pour_target"})
    keyframes: tuple[Keyframe, ...] = field(metadata={"doc": "scripted reference motion"})
    expected_states: tuple[ExpectedState, ...] = ()
    gmr: GMRFeatures | None = None
    feature_object: str = field(
        default="", metadata={"doc": "frame of the relative-pose features; default: object"}
    )
    stiffness: tuple[float, ...] = field(
        default=(1500.0, 1500.0, 1500.0, 100.0, 100.0, 100.0), metadata={"length": 6, "min": 0.0}
    )
    retreat: RelativePose | None = None
    timeout_factor: float = field(
        default=2.5, metadata={"min": 1.0, "doc": "timeout = factor x nominal duration"}
    )
    retry: Literal["restart", "resume"] = field(
        default="restart",
        metadata={
            "doc": "how the recover policy tries the skill again: restart (from the pose it "
            "started at) or resume (from the interrupted setpoint and phase); object frame"
        },
    )

    def __post_init__(self) -> None:
        if not self.keyframes:
            raise ValueError(f"skill {self.id!r} needs at least one keyframe")
        times = [k.t for k in self.keyframes]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise ValueError(f"skill {self.id!r}: keyframe times must increase, got {times}")
        spans = sorted((e.start, e.end) for e in self.expected_states)
        for (_, end), (start, _) in zip(spans, spans[1:], strict=False):
            if start < end - 1e-9:
                raise ValueError(f"skill {self.id!r}: expected_states intervals overlap")

    @property
    def duration(self) -> float:
        """Nominal duration (s): the time of the last keyframe."""
        return self.keyframes[-1].t

    @property
    def features_frame(self) -> str:
        return self.feature_object or self.object

    def expected_state_table(self) -> ExpectedStates:
        """The paper's g(s) for this skill, as the VLM expert judges frames against it.

        Raises:
            ValueError: The skill lists no expected states, or they do not cover [0, 1].
        """
        if not self.expected_states:
            raise ValueError(f"skill {self.id!r} lists no expected_states for the VLM")
        return ExpectedStates.from_table([(e.start, e.end, e.states) for e in self.expected_states])

    def gmr_spec(self) -> GMRSpec:
        """The GMR expert's feature specification for this skill (ValueError without one)."""
        if self.gmr is None:
            raise ValueError(f"skill {self.id!r} has no gmr section")
        g = self.gmr
        return GMRSpec(
            inputs=g.inputs,
            outputs=dict(g.outputs),
            n_components=g.n_components,
            reg_covar=g.reg_covar,
            noise=dict(g.noise),
            min_threshold=g.min_threshold,
        )


def expected_state_tables(skills: Sequence[SkillDefinition]) -> dict[str, ExpectedStates]:
    """g(s) per skill id, for the skills that list expected states (the VLM expert's input)."""
    return {s.id: s.expected_state_table() for s in skills if s.expected_states}
