"""The VLM expert: the classifier's prediction against the expected states g(s) (eqs. 6-7).

With ``O = O(X | F_t, a_nl)`` the class probabilities of the latest frame, ``p = argmax_x O``
and ``g = g(s_t)`` the set of classes expected at skill progress ``s_t``::

    p in g:      P = no anomaly,  C = max_x O / |g|                 (eq. 6)
    p not in g:  P = anomaly,     C = sum_{x not in g} O(x)         (eq. 7)

``g`` is given per skill as a table of progress intervals (:class:`ExpectedStates`); a transition
interval holds two classes, which halves the confidence there so other experts decide.

Between camera frames the last output holds: it judges the frame against ``g`` at the progress
at which the frame was taken, which is what the image shows. Before the first frame of a skill
the expert abstains (confidence 0).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from detectors.contracts import ExpertOutput, Observation
from detectors.vlm_model import CLASS_NAMES, VLMModel

# Tolerance on progress outside [0, 1] (a DMP phase mapped to progress can round past 1).
_PROGRESS_TOL = 1e-6


@dataclass(frozen=True)
class ExpectedStates:
    """The paper's g(s) for one skill: contiguous progress intervals covering [0, 1].

    Attributes:
        intervals: ``(lo, hi, classes)`` with ``lo < hi``, each covering ``[lo, hi)``; the last
            interval also includes ``hi = 1``.
    """

    intervals: tuple[tuple[float, float, frozenset[str]], ...]

    @classmethod
    def from_table(
        cls,
        table: Iterable[tuple[float, float, Iterable[str]]],
        class_names: Sequence[str] = CLASS_NAMES,
    ) -> ExpectedStates:
        """Build and validate, e.g. ``[(0, .4, {"pre"}), (.4, .6, {"pre", "effect"}), ...]``.

        Raises:
            ValueError: Gaps, overlaps, not covering [0, 1], empty or unknown class sets.
        """
        rows = [(float(lo), float(hi), frozenset(c)) for lo, hi, c in table]
        if not rows:
            raise ValueError("expected-state table is empty; it must cover progress [0, 1]")
        if rows[0][0] != 0.0 or rows[-1][1] != 1.0:
            raise ValueError(
                f"expected-state table must cover [0, 1]; it covers [{rows[0][0]}, {rows[-1][1]}]"
            )
        for i, (lo, hi, classes) in enumerate(rows):
            if not lo < hi:
                raise ValueError(f"expected-state interval {i}: need lo < hi, got [{lo}, {hi})")
            if i and lo != rows[i - 1][1]:
                raise ValueError(
                    f"expected-state interval {i} starts at {lo} but interval {i - 1} ends at "
                    f"{rows[i - 1][1]}; intervals must be contiguous"
                )
            unknown = sorted(classes - set(class_names))
            if not classes or unknown:
                raise ValueError(
                    f"expected-state interval {i}: classes {sorted(classes)} must be a non-empty "
                    f"subset of {list(class_names)}"
                )
        return cls(tuple(rows))

    def __call__(self, progress: float) -> frozenset[str]:
        """g(progress)."""
        if not (-_PROGRESS_TOL <= progress <= 1.0 + _PROGRESS_TOL):
            raise ValueError(f"progress must be in [0, 1], got {progress}")
        for _, hi, classes in self.intervals:
            if progress < hi:
                return classes
        return self.intervals[-1][2]


def vlm_decision(
    probs: np.ndarray | Sequence[float], expected: frozenset[str], class_names: Sequence[str]
) -> tuple[bool, float]:
    """Eqs. 6-7: ``(P, C)`` from class probabilities and the expected set."""
    probs = [float(p) for p in probs]
    best = max(range(len(probs)), key=probs.__getitem__)
    if class_names[best] in expected:
        return False, probs[best] / len(expected)
    return True, sum(p for p, c in zip(probs, class_names, strict=True) if c not in expected)


class VLMExpert:
    """Per-skill VLM anomaly expert.

    Args:
        model: The trained classifier.
        expected: Per skill id, its expected states g(s).
        name: Expert name reported in decisions.
    """

    def __init__(
        self, model: VLMModel, expected: Mapping[str, ExpectedStates], name: str = "vlm"
    ) -> None:
        self.model = model
        self.expected = {
            s: g
            if isinstance(g, ExpectedStates)
            else ExpectedStates.from_table(g, model.class_names)
            for s, g in expected.items()
        }
        for s, g in self.expected.items():
            used = set().union(*(c for _, _, c in g.intervals))
            if not used <= set(model.class_names):
                raise ValueError(
                    f"skill {s!r}: expected classes {sorted(used)} not all among the model's "
                    f"classes {list(model.class_names)}"
                )
        self.name = name
        self._keys = tuple(f"p_{c}" for c in model.class_names)
        self._last: ExpertOutput | None = None
        self._skill: str | None = None

    @property
    def skills(self) -> tuple[str, ...]:
        return tuple(self.expected)

    def _table(self, skill: str) -> ExpectedStates:
        g = self.expected.get(skill)
        if g is None:
            raise ValueError(
                f"VLM expert {self.name!r}: unknown skill {skill!r}; known skills: "
                f"{sorted(self.expected)}"
            )
        return g

    def reset(self, skill: str) -> None:
        """Start a skill: forget the held output (abstain until its first frame)."""
        self._table(skill)
        self._skill, self._last = skill, None

    def step(self, obs: Observation) -> ExpertOutput:
        """Classify ``obs.frame`` if there is one, else repeat the last output of this skill.

        Raises:
            ValueError: Unknown skill, progress outside [0, 1], a frame that is not
                (H, W, 3) uint8.
        """
        g = self._table(obs.skill)
        if obs.skill != self._skill:  # a skill change without reset(): never reuse its output
            self.reset(obs.skill)
        if obs.frame is None:
            return self._last if self._last is not None else ExpertOutput.abstain()
        check_frame(obs.frame)
        expected = g(obs.progress)
        probs = self.model.predict_proba(obs.frame, obs.description)
        anomaly, conf = vlm_decision(probs, expected, self.model.class_names)
        details = dict(zip(self._keys, probs.tolist(), strict=True))
        details["n_expected"] = float(len(expected))
        details["progress"] = float(obs.progress)
        self._last = ExpertOutput(anomaly=anomaly, confidence=conf, details=details)
        return self._last


def check_frame(frame: object, shape: tuple[int, int, int] | None = None) -> None:
    """Raise ValueError unless ``frame`` is an (H, W, 3) uint8 array (of ``shape`` if given)."""
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"frame must be a numpy array, got {type(frame).__name__}")
    if frame.dtype != np.uint8:
        raise ValueError(f"frame must be uint8 RGB, got dtype {frame.dtype}")
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.shape[0] < 1 or frame.shape[1] < 1:
        raise ValueError(f"frame must be (H, W, 3) RGB, got shape {frame.shape}")
    if shape is not None and frame.shape != tuple(shape):
        raise ValueError(f"frame must have shape {tuple(shape)}, got {frame.shape}")


__all__ = ["ExpectedStates", "VLMExpert", "check_frame", "vlm_decision"]
