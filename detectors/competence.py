"""Competence: whether an expert's input lies inside what it was taught, apart from anomaly.

An expert trained on some bottles, glasses and scenes can say two different things about a
tick: "this execution is going wrong" (an anomaly) and "I was never shown anything like this"
(unfamiliar). A monitor that reports both as anomalies stops a user's own bottle as if a spill
were about to happen; one that reports the second apart lets the user see what is new, choose
what to do (``supervisor.on_unfamiliar``) and teach it (``moe-demo adapt``).

The rule that keeps a real anomaly an anomaly (docs/design.md, Competence):

* **Context is judged once, at a skill execution's first judged tick**, before the arm has
  executed anything of the skill, and only by the modalities the task file names as measuring
  what the skill is handed (``gmr.context``: the held weight, and for a first skill the pose
  relative to where the user put the object). A later skill's start pose is where the skill
  before it took the arm: a deviation there is the execution going wrong (an overshooting
  approach), so it is never context. When a context modality is out of its taught range, every
  modality out of range on that tick is withheld with it (a heavier bottle also pulls the
  force off its course). The execution going wrong later is judged as always: a modality
  familiar at the start that leaves its range later is an anomaly, except a context reading
  that has not changed since the start (the held weight): it was judged once.
* **A context like a taught anomaly's is that anomaly.** Some anomalies are present from the
  start: an empty bottle is lighter than every taught bottle from the grasp on, which is how
  the paper's GMR detects it. Training records each task anomaly's context at every skill's
  start (:class:`TaughtContexts`); a start context within :data:`CONTEXT_TOLERANCE_STD`
  standard deviations of a taught anomaly's recorded contexts, value by value in every
  out-of-range group, is that anomaly, and the modality votes as usual. A context like
  neither the nominal executions nor a taught anomaly is unfamiliar.
* An unfamiliar modality is kept out of its expert's vote for the rest of the execution (its
  expectation does not hold for this object) and reported each tick as an
  :class:`Unfamiliarity` with how far it lies beyond the taught range, in its unit.
* The VLM's frames are judged by its feature and pixel densities every frame
  (:mod:`detectors.vlm`): a scene its densities place beyond the familiarity band's upper end
  has already lost its confidence (the other experts decide), and is reported as unfamiliar
  without withholding anything.

:class:`detectors.Monitor` turns these into :attr:`Decision.unfamiliar`: confirmed by the same
majority filter as an anomaly when an expert withheld a part of its vote (it would have alarmed
on something it was never taught), or when every expert is silent and one of them reports
unfamiliar input (nobody is left who can judge).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

# How near a taught anomaly's start contexts an out-of-range context must be to be that anomaly:
# within this many of their standard deviations of their mean, value by value (the sensor's
# repeatability as training saw it). Three, as four recorded episodes underestimate the spread:
# the empty bottle's weights, 1.89-2.14 N in training, admit 1.6-2.4 N, and a bottle with
# 60 ml in it (about 0.6 N more) is not empty.
CONTEXT_TOLERANCE_STD = 3.0
# The standard deviation's floor, as a share of the group's GMR noise (its unit): a context
# recorded identically every time still admits a little sensor noise.
CONTEXT_STD_FLOOR = 0.1


@dataclass(frozen=True)
class Unfamiliarity:
    """One part of an expert's input outside what it was taught.

    Attributes:
        expert: The expert's name (``"gmr"``, ``"vlm"``).
        part: What is new: a GMR modality and its feature groups (``"weight (held_weight)"``)
            or the VLM's ``"scene"``.
        amount: How far beyond the taught range, in ``unit``: for a one-value feature the signed
            distance past the threshold's nearer bound (+ above, - below); for several values
            the length of the part of the offset from the expected value that lies beyond the
            threshold ellipsoid; for the scene its density ratio (1: the 99th percentile of the
            training frames).
        unit: ``amount``'s unit (``"N"``, ``"m"``, ``"rad"``, ``"x p99"``).
        withheld: True when the expert kept this part out of its vote (it would otherwise have
            alarmed on something it was never taught); False when its confidence already gave
            the tick up to the other experts.
    """

    expert: str
    part: str
    amount: float
    unit: str
    withheld: bool

    def describe(self) -> str:
        """One line, e.g. ``"gmr weight (held_weight) +1.42 N beyond the taught range"``."""
        if self.unit == "x p99":
            return f"{self.expert} {self.part} at {self.amount:.2f} x its training p99"
        return f"{self.expert} {self.part} {self.amount:+.3g} {self.unit} beyond the taught range"


def describe_all(parts: Sequence[Unfamiliarity]) -> str:
    """The parts' descriptions joined by ``"; "``."""
    return "; ".join(p.describe() for p in parts)


@dataclass(frozen=True)
class AnomalousContext:
    """A task anomaly's context at a skill's start, as training recorded it.

    Attributes:
        anomaly: The anomaly's type (``"empty_bottle"``).
        samples: Per feature group, the values at the skill's first tick, ``(n, d)``.
    """

    anomaly: str
    samples: Mapping[str, np.ndarray]


class TaughtContexts:
    """Which GMR modalities measure each skill's context, and the taught anomalies' contexts.

    Args:
        modalities: Per skill id, its context modalities (the task file's ``gmr.context``);
            a skill without any has no context judgement.
        contexts: Per skill id, the anomalies whose start context lay outside the nominal
            range of a context modality when training recorded them.
    """

    def __init__(
        self,
        modalities: Mapping[str, Sequence[str]] | None = None,
        contexts: Mapping[str, Sequence[AnomalousContext]] | None = None,
    ) -> None:
        self.modalities = {s: tuple(m) for s, m in (modalities or {}).items() if m}
        self.contexts = {s: tuple(c) for s, c in (contexts or {}).items()}

    def match(
        self,
        skill: str,
        values: Mapping[str, np.ndarray],
        noise: Mapping[str, float],
    ) -> str | None:
        """The taught anomaly whose start context ``values`` lies within, or None.

        ``values``: the out-of-range feature groups' values. A taught anomaly matches when
        every value of these groups lies within ``CONTEXT_TOLERANCE_STD`` standard deviations
        of the mean of its recorded samples (floored at ``CONTEXT_STD_FLOOR * noise[g]``).
        """
        for ctx in self.contexts.get(skill, ()):
            if all(_near(ctx.samples.get(g), v, noise.get(g, 0.0)) for g, v in values.items()):
                return ctx.anomaly
        return None

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Flat arrays for an ``.npz`` (keys ``context/SKILL/ANOMALY/GROUP``; the modalities
        as ``context_modalities/SKILL``, an array of names)."""
        return {
            f"context_modalities/{skill}": np.array(names)
            for skill, names in self.modalities.items()
        } | {
            f"context/{skill}/{ctx.anomaly}/{g}": np.asarray(v, float)
            for skill, ctxs in self.contexts.items()
            for ctx in ctxs
            for g, v in ctx.samples.items()
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> TaughtContexts:
        """Inverse of :meth:`to_arrays` (other keys are ignored)."""
        grouped: dict[str, dict[str, dict[str, np.ndarray]]] = {}
        modalities: dict[str, tuple[str, ...]] = {}
        for key, value in arrays.items():
            parts = key.split("/")
            if len(parts) == 2 and parts[0] == "context_modalities":
                modalities[parts[1]] = tuple(str(v) for v in np.asarray(value).reshape(-1))
            if len(parts) == 4 and parts[0] == "context":
                _, skill, anomaly, group = parts
                grouped.setdefault(skill, {}).setdefault(anomaly, {})[group] = np.asarray(value)
        return cls(
            modalities,
            {
                skill: [AnomalousContext(a, s) for a, s in sorted(by_anomaly.items())]
                for skill, by_anomaly in grouped.items()
            },
        )

    def __len__(self) -> int:
        return sum(len(c) for c in self.contexts.values())


def _near(samples: np.ndarray | None, value: np.ndarray, noise: float) -> bool:
    if samples is None or len(samples) == 0:
        return False
    value = np.asarray(value, float).reshape(-1)
    samples = np.asarray(samples, float).reshape(len(samples), -1)
    std = samples.std(axis=0, ddof=1) if len(samples) > 1 else np.zeros(value.size)
    tolerance = CONTEXT_TOLERANCE_STD * np.maximum(std, CONTEXT_STD_FLOOR * noise)
    return bool((np.abs(value - samples.mean(axis=0)) <= tolerance).all())


def beyond_threshold(x: np.ndarray, mean: np.ndarray, epsilon: float) -> float:
    """How far ``x`` lies beyond the threshold ellipsoid around ``mean``, in x's unit.

    The Mahalanobis distance scales linearly along the ray from the mean, so the ray crosses
    the threshold (``epsilon = 1``) at ``mean + (x - mean) / epsilon``; what lies beyond is
    ``(x - mean) (1 - 1/epsilon)``. Returned signed for one value (+ above the mean), as a
    length for several.
    """
    offset = (np.asarray(x, float) - np.asarray(mean, float)) * (1.0 - 1.0 / epsilon)
    if offset.size == 1:
        return float(offset[0])
    return float(np.linalg.norm(offset))
