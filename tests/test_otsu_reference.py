"""Otsu's threshold against its definition, with a brute-force reference written here.

Definition (Otsu 1979): for a split of the gray levels into a dark class (levels <= t) and a bright
class (levels > t), with class weights w0, w1 and means m0, m1, the *between-class variance* is
``sigma_b^2(t) = w0 w1 (m0 - m1)^2``; Otsu's threshold maximises it (equivalently it minimises the
within-class variance, since the two add up to the total variance).

Convention (read from the code and OpenCV's ``THRESH_BINARY + THRESH_OTSU``): the threshold ``t`` is
the *last dark level*, i.e. binarisation is ``gray > t``. Splits with an empty class are not
candidates, so ``t`` ranges over 0..254 and the bright class is never empty.

Ties: levels between two occupied levels give the same split and the same sigma_b, so the maximiser
is a run of levels. OpenCV keeps the first strict maximum, i.e. the *lowest* level of the run, which
is an occupied level. The reference below returns that lowest level (with a relative tolerance of
1e-12 on sigma_b for floating-point ties); the binary image does not depend on the choice within
the run, and the tests check it as well.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from harness.vision.preprocess import binarise, gray_histogram, local_otsu_levels, otsu_level, otsu_threshold

_TIE_RTOL = 1e-12


def between_class_variance(values: np.ndarray) -> np.ndarray:
    """sigma_b^2(t) (256,) for every threshold t (dark <= t); -1 where a class is empty."""
    counts = np.bincount(values.ravel().astype(np.int64), minlength=256).astype(np.float64)
    p = counts / counts.sum()
    levels = np.arange(256, dtype=np.float64)
    w0 = np.cumsum(p)
    w1 = 1.0 - w0
    n0 = np.cumsum(counts)
    n1 = counts.sum() - n0
    s0 = np.cumsum(counts * levels)
    s1 = s0[-1] - s0
    out = np.full(256, -1.0)
    ok = (n0 > 0) & (n1 > 0)
    m0 = s0[ok] / n0[ok]
    m1 = s1[ok] / n1[ok]
    out[ok] = w0[ok] * w1[ok] * (m0 - m1) ** 2
    return out


def brute_force_otsu(values: np.ndarray) -> int:
    """The lowest t (last dark level) maximising sigma_b^2 over all 256 thresholds (0 if none splits)."""
    sigma = between_class_variance(values)
    best = sigma.max()
    if best < 0.0:
        return 0
    return int(np.flatnonzero(sigma >= best * (1.0 - _TIE_RTOL))[0])


def three_clusters(rng: np.random.Generator, shape: tuple[int, int] = (60, 80)) -> np.ndarray:
    """60 % of the pixels at 20, 30 % at 60, 10 % at 230, shuffled.

    Splits: {20} | {60, 230} has sigma_b = 0.6 * 0.4 * 82.5^2 = 1633.5, {20, 60} | {230} has
    0.9 * 0.1 * 196.67^2 = 3481: Otsu's threshold is 60 (the run 60..229), while the mean, 53, splits
    {20} | {60, 230}: a threshold at the mean binarises every 60 as bright.
    """
    n = shape[0] * shape[1]
    values = np.concatenate(
        [np.full(n * 6 // 10, 20), np.full(n * 3 // 10, 60), np.full(n - n * 6 // 10 - n * 3 // 10, 230)]
    )
    return rng.permutation(values).astype(np.uint8).reshape(shape)


def test_reference_reproduces_hand_computed_splits() -> None:
    """The brute force itself, on the three-cluster image whose variances are worked out by hand."""
    gray = three_clusters(np.random.default_rng(0))
    sigma = between_class_variance(gray)
    assert sigma[20] == pytest.approx(0.6 * 0.4 * (20.0 - (0.3 * 60 + 0.1 * 230) / 0.4) ** 2)
    assert sigma[60] == pytest.approx(0.9 * 0.1 * ((0.6 * 20 + 0.3 * 60) / 0.9 - 230.0) ** 2)
    assert np.all(sigma[60:230] == sigma[60])  # one split for the whole run
    assert brute_force_otsu(gray) == 60


@pytest.mark.parametrize(("dark", "bright"), [(0, 1), (30, 200), (60, 100), (0, 255), (254, 255)])
@pytest.mark.parametrize("bright_fraction", [0.05, 0.5, 0.9])
def test_two_levels_are_split_between_them(dark: int, bright: int, bright_fraction: float) -> None:
    """Any threshold in dark..bright-1 separates two levels perfectly: the binary image is the bright
    pixels exactly, whatever their share; by the tie rule the level is the dark one."""
    rng = np.random.default_rng(dark * 1000 + bright)
    gray = np.where(rng.random((40, 50)) < bright_fraction, bright, dark).astype(np.uint8)
    assert dark <= otsu_threshold(gray) < bright
    assert otsu_threshold(gray) == dark == brute_force_otsu(gray)
    np.testing.assert_array_equal(binarise(gray), (gray == bright).astype(np.uint8))


def test_threshold_is_not_the_mean_on_a_skewed_histogram() -> None:
    """Three clusters where the mean (53) lies in another split than Otsu's (60..229)."""
    gray = three_clusters(np.random.default_rng(1))
    expected = brute_force_otsu(gray)
    assert expected == 60
    # the case discriminates: a threshold at the mean splits differently
    assert not np.array_equal(gray > int(gray.mean()), gray > expected)
    assert otsu_threshold(gray) == expected
    np.testing.assert_array_equal(binarise(gray), (gray > expected).astype(np.uint8))
    np.testing.assert_array_equal(binarise(gray), (gray == 230).astype(np.uint8))


def test_ninety_percent_dark_with_a_third_cluster() -> None:
    """90 % dark pixels (70 % at 20, 20 % at 60) and 10 % bright at 200. Splits: 20 | 60, 200 has
    sigma_b = 0.7 * 0.3 * 86.67^2 = 1577, 20, 60 | 200 has 0.9 * 0.1 * 171.1^2 = 2635, so Otsu's
    threshold is 60; the mean, 46, splits 20 | 60, 200. The brute force over all 256 thresholds
    decides."""
    rng = np.random.default_rng(2)
    values = np.concatenate([np.full(2800, 20), np.full(800, 60), np.full(400, 200)])
    gray = rng.permutation(values).astype(np.uint8).reshape(50, 80)
    expected = brute_force_otsu(gray)
    sigma = between_class_variance(gray)
    assert expected == 60
    assert sigma[expected] == sigma.max()
    assert sigma[60] == pytest.approx(0.9 * 0.1 * ((0.7 * 20 + 0.2 * 60) / 0.9 - 200.0) ** 2)
    assert not np.array_equal(gray > int(gray.mean()), gray > expected)
    assert otsu_threshold(gray) == expected
    np.testing.assert_array_equal(binarise(gray), (gray == 200).astype(np.uint8))


def _random_image(rng: np.random.Generator, case: int) -> np.ndarray:
    """Random histograms of three kinds: uniform, Gaussian mixtures, a few discrete levels."""
    n = int(rng.integers(50, 4000))
    if case % 3 == 0:
        values = rng.integers(0, 256, n)
    elif case % 3 == 1:
        centres = rng.integers(0, 256, int(rng.integers(2, 5)))
        values = np.clip(np.rint(rng.normal(rng.choice(centres, n), rng.uniform(1.0, 30.0))), 0, 255)
    else:
        values = rng.choice(rng.integers(0, 256, int(rng.integers(2, 6))), n)
    return values.astype(np.uint8).reshape(1, n)


@pytest.mark.parametrize("case", range(60))
def test_random_histograms_maximise_between_class_variance(case: int) -> None:
    rng = np.random.default_rng(1000 + case)
    gray = _random_image(rng, case)
    level = otsu_threshold(gray)
    sigma = between_class_variance(gray)
    # the definition: no threshold separates the classes better ...
    assert sigma[level] >= sigma.max() * (1.0 - _TIE_RTOL)
    # ... and of the maximising run, the lowest level (an occupied one)
    assert level == brute_force_otsu(gray)
    assert np.any(gray == level)
    np.testing.assert_array_equal(binarise(gray), (gray > level).astype(np.uint8))


def test_masked_pixels_do_not_count() -> None:
    """The level is the brute-force Otsu of the valid pixels alone; what the masked pixels hold (here
    contents that move the unmasked level to 70, 90 or 87) does not matter. Every pixel, masked or
    not, is thresholded with that level."""
    rng = np.random.default_rng(3)
    gray = three_clusters(rng, (60, 80))
    mask = np.ones(gray.shape, np.uint8)
    mask[:, 50:] = 0
    expected = brute_force_otsu(gray[mask.astype(bool)])
    assert expected == 60
    for fill in (np.uint8(70), np.uint8(90), gray[:, 50:] // 4 + 30):
        polluted = gray.copy()
        polluted[:, 50:] = fill
        assert brute_force_otsu(polluted) != expected  # the masked part would move the level
        assert otsu_threshold(polluted, mask) == expected
        assert otsu_threshold(polluted, mask.astype(bool)) == expected
        np.testing.assert_array_equal(binarise(polluted, mask), (polluted > expected).astype(np.uint8))
    assert otsu_threshold(gray, np.zeros_like(mask)) == 0  # no valid pixel: 0, as documented


def test_masked_random_histograms() -> None:
    rng = np.random.default_rng(4)
    for case in range(20):
        gray = rng.integers(0, 256, (30, 40)).astype(np.uint8)
        gray[rng.random(gray.shape) < 0.5] = int(rng.integers(0, 256))  # a heavy level, partly masked
        mask = rng.random(gray.shape) < rng.uniform(0.2, 0.8)
        expected = brute_force_otsu(gray[mask])
        assert otsu_threshold(gray, mask) == expected, f"case {case}"


def test_local_levels_are_otsu_levels_not_means() -> None:
    """Every square of a fine, stationary three-cluster texture has Otsu's split {20, 60} | {230}
    (sigma_b 3481 against 1634 for the other split: a wide margin for the squares' sampling
    fluctuations), so every interpolated level lies in 60..229; a mean (about 53) would not."""
    rng = np.random.default_rng(5)
    tile = three_clusters(rng, (10, 10))  # exactly 60 / 30 / 10 pixels
    gray = np.tile(tile, (16, 20))
    levels = local_otsu_levels(gray, 64)
    assert levels.min() >= 60.0 - 1e-3  # interpolating equal levels may lose one float32 ulp
    assert levels.max() < 230.0
    binary = binarise(gray, block_px=64)
    np.testing.assert_array_equal(binary[gray == 20], 0)
    np.testing.assert_array_equal(binary[gray == 230], 1)


def test_compiled_level_is_opencvs_on_varied_histograms() -> None:
    """otsu_level repeats OpenCV's THRESH_OTSU arithmetic: the same level on uniform, few-valued,
    narrow, bimodal and two-pixel images (a different order of the sums would split ties differently)."""
    rng = np.random.default_rng(30)
    for trial in range(600):
        n = int(rng.integers(1, 4000))
        values = [
            rng.integers(0, 256, n),
            rng.choice(rng.integers(0, 256, int(rng.integers(1, 5))), n),
            rng.normal(rng.uniform(0, 255), rng.uniform(0.1, 40), n),
            np.concatenate([rng.normal(60, 10, n), rng.normal(180, 20, n // 3 + 1)]),
            rng.integers(0, 256, 2),
        ][trial % 5]
        gray = np.clip(values, 0, 255).astype(np.uint8).reshape(1, -1)
        opencv, _ = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        assert otsu_level(gray_histogram(gray)) == int(opencv), f"trial {trial}"


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (3, 8), (13, 77), (256, 256)])
def test_histogram_counts_every_pixel(shape: tuple[int, int]) -> None:
    gray = np.random.default_rng(shape[1]).integers(0, 256, shape, dtype=np.uint8)
    np.testing.assert_array_equal(gray_histogram(gray), np.bincount(gray.reshape(-1), minlength=256))
    np.testing.assert_array_equal(gray_histogram(gray.T), np.bincount(gray.reshape(-1), minlength=256))
    with pytest.raises(ValueError, match="uint8"):
        gray_histogram(gray.astype(np.uint16))
