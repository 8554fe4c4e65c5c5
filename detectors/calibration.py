"""Calibrating the experts' confidences, so that winner-takes-all compares like with like.

The fusion (eq. 8) lets the more confident expert decide. That is only fair if both
confidences mean the same thing: the probability that the expert's verdict is right. An
uncalibrated softmax is not that (a network trained to a small loss says 0.95 where it is right
80 % of the time), and neither is the GMR's sigmoid for an arbitrary alpha.

* **Reliability** (:func:`reliability`, :func:`expected_calibration_error`): confidences are
  binned in equal-width bins of [0, 1]; per bin, the mean confidence against the share of right
  answers. ECE = sum_b (n_b / n) |acc_b - conf_b| (Guo et al., 2017, with 15 bins).
* **The VLM** (:func:`fit_temperature`): temperature scaling, ``softmax(z / T)`` with the one
  ``T > 0`` that minimises the negative log-likelihood of held-out frames. It keeps every
  argmax (so accuracy and the expert's verdicts are unchanged) and only spreads or sharpens
  the probabilities.
* **The GMR** (:func:`fit_gmr_alpha`): eq. 5's ``C = 1 / (1 + exp(-alpha |epsilon - 1|))``,
  with the alpha that minimises the negative log-likelihood of "the verdict is right" on
  held-out ticks, the same criterion.
* **Out-of-distribution frames** (:class:`FeatureDensity`): class-conditional Gaussians with one
  shared covariance on the VLM's last hidden features (Lee et al., 2018). A frame's score is its
  smallest squared Mahalanobis distance to a class mean; a frame far from every class is one the
  network has not learned to judge, whatever its softmax says.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

ECE_BINS = 15  # Guo et al. (2017)
_LOG_T_BOUNDS = (-3.0, 3.0)  # T in [0.05, 20]
_LOG_ALPHA_BOUNDS = (-4.0, 4.0)  # alpha in [0.02, 55]


def reliability(confidence: np.ndarray, correct: np.ndarray, bins: int = ECE_BINS) -> dict:
    """Per equal-width confidence bin: count, mean confidence and share of right answers.

    Args:
        confidence: (N,) confidences in [0, 1].
        correct: (N,) whether each verdict was right.
        bins: Number of bins of [0, 1].

    Returns:
        ``{"edges", "count", "confidence", "accuracy", "ece", "n"}`` (lists; empty bins have
        ``None`` confidence and accuracy).
    """
    conf = np.asarray(confidence, float).ravel()
    ok = np.asarray(correct, bool).ravel()
    if conf.shape != ok.shape:
        raise ValueError(f"need one verdict per confidence, got {conf.shape} and {ok.shape}")
    edges = np.linspace(0.0, 1.0, bins + 1)
    index = np.clip(np.searchsorted(edges, conf, side="right") - 1, 0, bins - 1)
    count, mean_c, acc = [], [], []
    ece = 0.0
    for b in range(bins):
        sel = index == b
        n = int(sel.sum())
        count.append(n)
        if n:
            mean_c.append(float(conf[sel].mean()))
            acc.append(float(ok[sel].mean()))
            ece += n * abs(acc[-1] - mean_c[-1])
        else:
            mean_c.append(None)
            acc.append(None)
    n_all = len(conf)
    return {
        "edges": edges.tolist(),
        "count": count,
        "confidence": mean_c,
        "accuracy": acc,
        "ece": ece / n_all if n_all else float("nan"),
        "n": n_all,
    }


def expected_calibration_error(
    confidence: np.ndarray, correct: np.ndarray, bins: int = ECE_BINS
) -> float:
    """ECE = sum_b (n_b / n) |acc_b - conf_b| over equal-width bins (see :func:`reliability`)."""
    return float(reliability(confidence, correct, bins)["ece"])


def _golden_min(f, lo: float, hi: float, iterations: int = 60) -> float:
    """The minimiser of a unimodal ``f`` on [lo, hi] by golden-section search."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = f(d)
    return (a + b) / 2.0


def _log_softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


def softmax(logits: np.ndarray, temperature: float = 1.0) -> np.ndarray:
    """Row-wise ``softmax(z / T)``."""
    return np.exp(_log_softmax(np.asarray(logits, float) / temperature))


def fit_temperature(logits: np.ndarray, labels: np.ndarray) -> float:
    """The temperature T minimising the mean NLL of ``softmax(logits / T)`` at ``labels``.

    The NLL is convex in 1/T, so a golden-section search on log T finds the optimum.

    Args:
        logits: (N, C) held-out logits (never the evaluation set's).
        labels: (N,) true class indices.
    """
    z = np.asarray(logits, float)
    y = np.asarray(labels, int)
    if z.ndim != 2 or len(z) != len(y) or not len(y):
        raise ValueError(f"need (N, C) logits and N labels, got {z.shape} and {y.shape}")
    rows = np.arange(len(y))

    def nll(log_t: float) -> float:
        return float(-_log_softmax(z / math.exp(log_t))[rows, y].mean())

    return math.exp(_golden_min(nll, *_LOG_T_BOUNDS))


def gmr_confidence_of(margin: np.ndarray, alpha: float) -> np.ndarray:
    """Eq. 5 in terms of the margin ``|epsilon - 1|``: ``1 / (1 + exp(-alpha * margin))``."""
    return 1.0 / (1.0 + np.exp(-alpha * np.asarray(margin, float)))


def fit_gmr_alpha(margin: np.ndarray, correct: np.ndarray) -> float:
    """The alpha that minimises the NLL of "the GMR's verdict is right" with eq. 5's C.

    Args:
        margin: (N,) ``|epsilon - 1|`` of the modality that set each tick's confidence.
        correct: (N,) whether each tick's verdict matched the ground truth.
    """
    m = np.asarray(margin, float)
    ok = np.asarray(correct, bool)
    if m.shape != ok.shape or not len(m):
        raise ValueError(f"need one verdict per margin, got {m.shape} and {ok.shape}")

    def nll(log_alpha: float) -> float:
        c = np.clip(gmr_confidence_of(m, math.exp(log_alpha)), 1e-12, 1.0 - 1e-12)
        return float(-np.where(ok, np.log(c), np.log1p(-c)).mean())

    return math.exp(_golden_min(nll, *_LOG_ALPHA_BOUNDS))


@dataclass(frozen=True)
class FeatureDensity:
    """Class-conditional Gaussians with one shared covariance on a network's hidden features.

    ``score(h) = min_c (h - mu_c)^T Sigma^-1 (h - mu_c)`` (a squared Mahalanobis distance;
    about the feature dimension for typical in-distribution frames). ``reference`` is the
    score's 99th percentile on held-out in-distribution frames: :meth:`ratio` divides by it, so
    1 means "as unusual as the most unusual 1 % of frames like the training data".

    Attributes:
        means: (C, D) class means of the training features.
        precision: (D, D) inverse of the shared (shrunk) covariance.
        reference: The 99th percentile of held-out scores.
    """

    means: np.ndarray
    precision: np.ndarray
    reference: float

    @classmethod
    def fit(
        cls,
        features: np.ndarray,
        labels: np.ndarray,
        held_out: np.ndarray,
        n_classes: int,
        quantile: float = 0.99,
    ) -> FeatureDensity:
        """Fit on training features and their labels; take the reference on ``held_out``."""
        from sklearn.covariance import LedoitWolf  # imported here: sklearn import is slow

        h = np.asarray(features, float)
        y = np.asarray(labels, int)
        means = np.stack(
            [h[y == c].mean(0) if np.any(y == c) else h.mean(0) for c in range(n_classes)]
        )
        centred = h - means[y]
        precision = LedoitWolf().fit(centred).precision_
        density = cls(means, precision, 1.0)
        reference = float(np.quantile(density.score(held_out), quantile))
        return cls(means, precision, max(reference, 1e-9))

    def score(self, features: np.ndarray) -> np.ndarray:
        """(N,) smallest squared Mahalanobis distance of each (N, D) feature row."""
        h = np.atleast_2d(np.asarray(features, float))
        d = h[:, None, :] - self.means[None, :, :]  # (N, C, D)
        return np.einsum("ncd,de,nce->nc", d, self.precision, d).min(axis=1)

    def ratio(self, features: np.ndarray) -> np.ndarray:
        """(N,) score over the held-out reference: <= 1 for 99 % of in-distribution frames."""
        return self.score(features) / self.reference

    def to_dict(self) -> dict:
        return {
            "means": self.means.tolist(),
            "precision": self.precision.tolist(),
            "reference": float(self.reference),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> FeatureDensity:
        return cls(
            np.asarray(data["means"], float),
            np.asarray(data["precision"], float),
            float(data["reference"]),
        )


def in_distribution_weight(ratio: float, full: float = 1.0, zero: float = 2.0) -> float:
    """How much of its confidence the VLM keeps on a frame of OOD ``ratio``: 1 up to ``full``,
    falling linearly to 0 at ``zero``."""
    if ratio <= full:
        return 1.0
    if ratio >= zero:
        return 0.0
    return (zero - ratio) / (zero - full)


def frame_ood_ratio(*ratios: float | np.ndarray) -> float | np.ndarray:
    """A frame's OOD ratio from its densities' ratios (feature, pixel, ...): the largest, as
    a frame unlike the training frames by any one measure is unlike them; NaN ratios (no such
    density) are left out, NaN if none is left. Numbers give a float; (N,) arrays, one ratio
    per frame, give the (N,) ratios frame by frame."""
    largest = np.fmax.reduce(np.broadcast_arrays(*(np.asarray(r, float) for r in ratios)))
    return float(largest) if np.ndim(largest) == 0 else largest


def scene_ood_ratio(ratios: Sequence[float]) -> float:
    """The scene's OOD ratio: the median of the ratios of a skill execution's frames so far.

    One frame's ratio moves with what the frame shows (the arm's pose, the stream, the box
    half hidden by the gripper), while a change of scene (a camera moved, another light) lasts
    the whole execution. The median of the frames so far measures the scene; it ignores one
    odd frame, which an anomaly's own frame may well be, so an anomaly in a familiar scene
    keeps the VLM's weight. NaN ratios (no density) are left out; NaN if none is left.

    Why: under the held-out moved box camera the VLM's decisive frames had ratios of 0.95-1.2
    while the rotation's frames before them had a median of 1.5-1.7 (dev episodes; nominal
    ones at most 0.43), so the frame's own ratio let a VLM that had never seen that view decide.
    """
    finite = [float(r) for r in ratios if not math.isnan(r)]
    return float(np.median(finite)) if finite else math.nan


def familiarity_weight(ratios: Sequence[float], band: tuple[float, float] = (1.0, 2.0)) -> float:
    """The share of its confidence the VLM keeps on the latest of a skill execution's frames:
    :func:`in_distribution_weight` of the larger of that frame's ratio (``ratios[-1]``) and
    the scene's (:func:`scene_ood_ratio` of ``ratios``, the execution's frames so far)."""
    return in_distribution_weight(max(float(ratios[-1]), scene_ood_ratio(ratios)), *band)


__all__ = [
    "ECE_BINS",
    "FeatureDensity",
    "expected_calibration_error",
    "familiarity_weight",
    "fit_gmr_alpha",
    "fit_temperature",
    "gmr_confidence_of",
    "in_distribution_weight",
    "reliability",
    "scene_ood_ratio",
    "softmax",
]
