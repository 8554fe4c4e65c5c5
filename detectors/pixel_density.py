"""A density on the camera's pixels: how far a frame lies from the span of the training frames.

The VLM's feature density (:class:`detectors.calibration.FeatureDensity`) lives in the
network's own features, which training shapes to tell ``pre``, ``effect`` and ``unsatisfied``
apart and so to ignore much of what a scene change alters: with boxes turned +-15 deg in box
grasping's VLM data, the held-out moved camera (5 cm, 3 deg) looks familiar to it (frame ratio
median 1.19; 1.38 without the turned boxes) and the VLM's wrong verdicts there decide (7 of 30
dev grasps stopped; none without the turned boxes). A moved camera,
another table or another
light changes every pixel of the static background, which no skill's motion does, so the
pixels themselves measure the scene.

The score of a frame ``x`` (downsampled to ``side x side`` colour pixels, values in [0, 1],
flattened to ``D = 3 side^2``) is its squared distance from the training frames' principal
subspace:

    score(x) = || (x - mu) - U^T U (x - mu) ||^2,

with ``mu`` the training frames' mean and ``U`` (k, D) their first ``k`` principal directions
(orthonormal rows). ``reference`` is the score's 99th percentile on held-out frames like the
training ones, so :meth:`PixelDensity.ratio` reads as the feature density's does: 1 is "as
unusual as the most unusual 1 % of held-out training-like frames". A frame costs a resize and
two (k, D) products: about 0.07 ms at box grasping's ``side = 20``, ``k = 64`` (one thread,
beside a test run; the VLM's own forward pass about 1.2 ms).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np


def pixel_vectors(frames: np.ndarray, side: int) -> np.ndarray:
    """uint8 (N, H, W, 3) or (H, W, 3) RGB frames -> (N, 3 side^2) float64 in [0, 1]
    (resized with ``cv2.INTER_AREA``, the mean of each block of pixels)."""
    batch = np.asarray(frames)
    batch = batch[None] if batch.ndim == 3 else batch
    if batch.ndim != 4 or batch.shape[-1] != 3:
        raise ValueError(f"expected (N, H, W, 3) RGB frames, got shape {batch.shape}")
    if len(batch) == 0:
        return np.zeros((0, 3 * side * side))
    small = np.stack([cv2.resize(f, (side, side), interpolation=cv2.INTER_AREA) for f in batch])
    return small.reshape(len(batch), -1).astype(np.float64) / 255.0


@dataclass(frozen=True)
class PixelDensity:
    """The training frames' principal subspace in pixel space, and a reference residual.

    Attributes:
        mean: (D,) mean of the training frames' pixel vectors.
        components: (k, D) their first k principal directions, orthonormal rows.
        side: Side in pixels the frames are downsampled to (D = 3 side^2).
        reference: The 99th percentile of held-out frames' scores.
    """

    mean: np.ndarray
    components: np.ndarray
    side: int
    reference: float

    @classmethod
    def fit(
        cls,
        frames: np.ndarray,
        held_out: np.ndarray,
        n_components: int = 64,
        side: int = 20,
        quantile: float = 0.99,
        seed: int = 0,
    ) -> PixelDensity:
        """Fit the subspace on ``frames`` and take the reference on ``held_out`` (uint8 RGB)."""
        from sklearn.decomposition import PCA  # imported here: sklearn import is slow

        x = pixel_vectors(frames, side)
        k = min(int(n_components), len(x) - 1, x.shape[1])
        if k < 1:
            raise ValueError(f"need at least 2 training frames for a pixel density, got {len(x)}")
        pca = PCA(k, svd_solver="randomized", random_state=seed).fit(x)
        density = cls(pca.mean_, pca.components_, int(side), 1.0)
        reference = float(np.quantile(density.score(held_out), quantile))
        return cls(pca.mean_, pca.components_, int(side), max(reference, 1e-12))

    def score(self, frames: np.ndarray) -> np.ndarray:
        """(N,) squared residual of each frame off the training subspace."""
        centred = pixel_vectors(frames, self.side) - self.mean
        residual = centred - (centred @ self.components.T) @ self.components
        return np.einsum("nd,nd->n", residual, residual)

    def ratio(self, frames: np.ndarray) -> np.ndarray:
        """(N,) score over the held-out reference: <= 1 for 99 % of training-like frames."""
        return self.score(frames) / self.reference

    def to_dict(self) -> dict:
        return {
            "mean": self.mean.tolist(),
            "components": self.components.tolist(),
            "side": int(self.side),
            "reference": float(self.reference),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> PixelDensity:
        return cls(
            np.asarray(data["mean"], float),
            np.asarray(data["components"], float),
            int(data["side"]),
            float(data["reference"]),
        )
