"""Histogram matching of a frame to the map under its footprint (harness.vision.radiometry)."""

from __future__ import annotations

import numpy as np

from harness.vision.edges import make_detector
from harness.vision.preprocess import otsu_threshold
from harness.vision.radiometry import match_histogram


def _scene(seed: int = 1) -> np.ndarray:
    """A gray scene of two populations (fields, 60 +- 12, and roads/roofs, 170 +- 15)."""
    rng = np.random.default_rng(seed)
    bright = rng.random((120, 160)) < 0.35
    return np.clip(
        np.where(bright, rng.normal(170, 15, bright.shape), rng.normal(60, 12, bright.shape)), 0, 255
    ).astype(np.uint8)


def test_matching_an_image_to_itself_changes_nothing() -> None:
    scene = _scene()
    assert np.array_equal(match_histogram(scene, scene), scene)


def test_a_monotone_radiometric_change_is_undone_to_within_the_rounding() -> None:
    """Another date's exposure and gamma: a monotone map of the same ground's levels. Matching the frame
    to the map brings every pixel back to within the quantisation the change caused (2 levels where the
    gamma compresses 255 levels into fewer)."""
    scene = _scene()
    changed = np.clip(255.0 * (scene / 255.0) ** 1.8 * 0.9 + 12.0, 0, 255).round().astype(np.uint8)
    restored = match_histogram(changed, scene)
    assert np.abs(restored.astype(int) - scene.astype(int)).mean() < 1.0
    assert otsu_threshold(changed) != otsu_threshold(scene)
    # Otsu now splits the frame exactly where it splits the map
    assert np.array_equal(restored > otsu_threshold(restored), scene > otsu_threshold(scene))


def test_the_table_is_monotone_and_masked_pixels_do_not_count() -> None:
    scene = _scene()
    frame = _scene(seed=2)
    mask = np.zeros(frame.shape, np.uint8)
    mask[:, :80] = 1
    poisoned = frame.copy()
    poisoned[:, 80:] = 255  # masked: must not move the table
    a = match_histogram(frame, scene, mask)
    b = match_histogram(poisoned, scene, mask)
    assert np.array_equal(a[:, :80], b[:, :80])
    levels = np.arange(256, dtype=np.uint8).reshape(16, 16)
    ramp = match_histogram(levels, scene)
    assert np.all(np.diff(ramp.ravel().astype(int)) >= 0)


def test_too_few_valid_pixels_leave_the_frame_unchanged() -> None:
    scene = _scene()
    mask = np.zeros(scene.shape, np.uint8)
    mask[0, :10] = 1
    frame = _scene(seed=3)
    assert np.array_equal(match_histogram(frame, scene, mask), frame)


def test_svr_float_hm_is_the_paper_svr_with_the_normalisation_flag() -> None:
    plain, hm = make_detector("svr-float"), make_detector("svr-float-hm")
    assert np.array_equal(plain.truth_table, hm.truth_table)
    assert hm.match_map_histogram and not plain.match_map_histogram
