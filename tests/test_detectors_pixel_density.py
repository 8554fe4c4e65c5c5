"""The pixel-space scene density (detectors/pixel_density.py): a moved view stands out, an
object moving in a familiar scene does not."""

import numpy as np
import pytest

from detectors.calibration import frame_ood_ratio
from detectors.pixel_density import PixelDensity, pixel_vectors


def _scene(rng, shift_px=0, n=1, side=80):
    """Frames of one static textured background seen ``shift_px`` pixels to the right (a
    camera moved sideways), each with a bright 12-pixel square (the object, the arm) drawn at
    a random place, and 2 % pixel noise."""
    # Patches of 4 x 4 pixels, one colour each (a table's, a wall's, a fixture's): what the
    # density's 20 x 20 downsampling of an 80-pixel frame still resolves.
    patches = np.random.default_rng(0).integers(40, 200, (side // 4, (side + 16) // 4, 3))
    background = patches.repeat(4, axis=0).repeat(4, axis=1).astype(float)
    frames = []
    for _ in range(n):
        f = background[:, 8 + shift_px : 8 + shift_px + side].copy()
        r, c = rng.integers(0, side - 12, 2)
        f[r : r + 12, c : c + 12] = 250
        f += rng.normal(0, 5, f.shape)
        frames.append(np.clip(f, 0, 255).astype(np.uint8))
    return np.stack(frames)


def test_a_moved_view_scores_above_the_reference_and_a_familiar_one_below():
    rng = np.random.default_rng(1)
    density = PixelDensity.fit(_scene(rng, n=300), _scene(rng, n=60), n_components=16)
    familiar = density.ratio(_scene(rng, n=40))
    moved = density.ratio(_scene(rng, shift_px=4, n=40))  # 4 px of 80: 5 % of the view
    assert np.median(familiar) < 1.0
    assert np.quantile(familiar, 0.9) < 1.5
    assert np.min(moved) > 2.0 * np.max(familiar)


def test_the_density_survives_its_file_form_and_fits_any_frame_size():
    rng = np.random.default_rng(2)
    density = PixelDensity.fit(_scene(rng, n=50), _scene(rng, n=10), n_components=8, side=10)
    again = PixelDensity.from_dict(density.to_dict())
    frames = _scene(rng, n=5)
    np.testing.assert_allclose(again.ratio(frames), density.ratio(frames))
    # A frame of another size is resized to the density's side: (N, 3 side^2) vectors.
    assert pixel_vectors(frames[:, :40, :60], 10).shape == (5, 300)
    assert density.ratio(frames[0]).shape == (1,)


def test_the_frame_ratio_is_the_larger_of_the_densities_and_ignores_a_missing_one():
    assert frame_ood_ratio(0.4, 2.5) == 2.5
    assert frame_ood_ratio(1.2, float("nan")) == 1.2
    assert np.isnan(frame_ood_ratio(float("nan"), float("nan")))
    # Frame by frame for (N,) arrays, as VLMModel.ood_ratio_batch gives them
    per_frame = frame_ood_ratio(np.array([0.4, 1.2, np.nan]), np.array([2.5, np.nan, np.nan]))
    np.testing.assert_array_equal(per_frame, [2.5, 1.2, np.nan])


def test_bad_frames_and_too_few_of_them_are_refused():
    with pytest.raises(ValueError, match=r"\(N, H, W, 3\)"):
        pixel_vectors(np.zeros((4, 8, 8), np.uint8), 4)
    with pytest.raises(ValueError, match="at least 2 training frames"):
        PixelDensity.fit(np.zeros((1, 8, 8, 3), np.uint8), np.zeros((1, 8, 8, 3), np.uint8))
