"""Gray conversion, local Otsu levels and binarisation against references written here.

The local levels are checked against their documented construction, rebuilt with numpy: squares
``block_px`` wide (clipped to the image) centred every ``block_px // 4`` pixels, each square's level
by the brute-force Otsu of tests/test_otsu_reference.py, linear interpolation between the centres,
and with a mask only the squares with at least MIN_VALID_FRACTION of valid pixels, normalised.
Squares are at least 8 x 8 pixels in the random cases: in tiny ones two different splits can tie.
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.vision.preprocess import GRAY_WEIGHTS, MIN_VALID_FRACTION, binarise, local_otsu_levels, to_gray

from .test_otsu_reference import brute_force_otsu

# float32 interpolation of levels <= 255: a few ulps of 255 (1.5e-5 each)
LEVEL_ATOL = 1e-3


def centres(n: int, stride: int) -> np.ndarray:
    """Centres every ``stride`` pixels from 0 to n - 1 inclusive, evenly spread."""
    count = max(1, round((n - 1) / stride) + 1)
    return np.round(np.linspace(0, n - 1, count)).astype(int)


def reference_levels(gray: np.ndarray, block: int, mask: np.ndarray | None = None) -> np.ndarray:
    h, w = gray.shape
    valid = np.ones(gray.shape, bool) if mask is None else mask.astype(bool)
    rc, cc = centres(h, max(1, block // 4)), centres(w, max(1, block // 4))
    half = block // 2
    levels = np.zeros((len(rc), len(cc)))
    known = np.zeros_like(levels)
    for i, r in enumerate(rc):
        for j, c in enumerate(cc):
            rows, cols = slice(max(0, r - half), r + half + 1), slice(max(0, c - half), c + half + 1)
            square, ok = gray[rows, cols], valid[rows, cols]
            if ok.sum() >= MIN_VALID_FRACTION * ok.size:
                levels[i, j], known[i, j] = brute_force_otsu(square[ok]), 1.0
    wr = np.array([np.interp(np.arange(h), rc, e) for e in np.eye(len(rc))])  # (centres, pixels)
    wc = np.array([np.interp(np.arange(w), cc, e) for e in np.eye(len(cc))])
    weighted, weight = wr.T @ (levels * known) @ wc, wr.T @ known @ wc
    fallback = float(brute_force_otsu(gray[valid])) if valid.any() else 0.0
    return np.where(weight > 1e-6, weighted / np.where(weight > 1e-6, weight, 1.0), fallback)


def textured(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """A gradient with coarse blobs and noise: every square has its own histogram and level."""
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    base = 60 + 120 * cols / shape[1] + 40 * np.sin(rows / 5.0) * np.cos(cols / 7.0)
    return np.clip(base + rng.normal(0, 25, shape), 0, 255).astype(np.uint8)


def test_gray_is_the_papers_weighted_sum_rounded() -> None:
    rgb = np.random.default_rng(1).integers(0, 256, (40, 50, 3), dtype=np.uint8)
    r, g, b = GRAY_WEIGHTS
    exact = r * rgb[..., 0] + g * rgb[..., 1] + b * rgb[..., 2]
    gray = to_gray(rgb)
    assert gray.dtype == np.uint8 and gray.shape == (40, 50)
    diff = np.abs(gray.astype(float) - exact)
    assert diff.max() <= 0.5 + 1e-4  # rounded (float32 weights: ties may go either way)
    assert GRAY_WEIGHTS == (0.2989, 0.5870, 0.1140)
    already = rgb[..., 0]
    assert to_gray(already) is already


@pytest.mark.parametrize(("shape", "block"), [((37, 53), 16), ((40, 29), 9), ((20, 20), 8), ((12, 31), 12)])
def test_local_levels_are_the_interpolated_otsu_levels_of_the_squares(shape: tuple[int, int], block: int) -> None:
    gray = textured(np.random.default_rng(block), shape)
    out = local_otsu_levels(gray, block)
    assert out.dtype == np.float32 and out.shape == shape
    np.testing.assert_allclose(out, reference_levels(gray, block), rtol=0, atol=LEVEL_ATOL)


@pytest.mark.parametrize(("shape", "block"), [((37, 53), 16), ((40, 29), 9), ((12, 31), 8)])
def test_masked_local_levels_use_only_squares_with_enough_valid_pixels(shape: tuple[int, int], block: int) -> None:
    rng = np.random.default_rng(100 + block)
    gray = textured(rng, shape)
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    mask = ((rows + 0.7 * cols) < 0.9 * shape[0]) & (rng.random(shape) < 0.8)  # a diagonal edge of nodata, holes
    out = local_otsu_levels(gray, block, mask.astype(np.uint8))
    assert out.dtype == np.float32 and out.shape == shape
    np.testing.assert_allclose(out, reference_levels(gray, block, mask), rtol=0, atol=LEVEL_ATOL)


def test_a_square_with_exactly_the_minimum_valid_fraction_has_a_level() -> None:
    """block 3 (half 1, stride 1): the corner squares hold 4 pixels; one valid pixel is exactly 25 %.
    Valid pixels: 200 in the top-left corner, 10 and 30 in the bottom-right corner. The top-left square
    has its own level (Otsu of one pixel: 0); were it refused, the nearby pixels would take the others'."""
    gray = np.full((6, 6), 120, np.uint8)
    mask = np.zeros((6, 6), np.uint8)
    gray[0, 0], mask[0, 0] = 200, 1
    gray[5, 5], gray[5, 4], mask[5, 5], mask[5, 4] = 10, 30, 1, 1
    out = local_otsu_levels(gray, 3, mask)
    np.testing.assert_allclose(out, reference_levels(gray, 3, mask.astype(bool)), rtol=0, atol=LEVEL_ATOL)
    assert out[0, 0] == 0.0 and out[5, 5] == 10.0


def test_binarise_paths_agree_and_threshold_strictly_above_the_level() -> None:
    gray = textured(np.random.default_rng(4), (30, 40))
    level = brute_force_otsu(gray)
    fast = binarise(gray)
    assert fast.dtype == np.uint8 and set(np.unique(fast)) == {0, 1}
    np.testing.assert_array_equal(fast, (gray > level).astype(np.uint8))
    np.testing.assert_array_equal(binarise(gray, np.ones(gray.shape, np.uint8)), fast)  # the generic path
    mask = np.zeros(gray.shape, np.uint8)
    mask[:, :20] = 1
    np.testing.assert_array_equal(binarise(gray, mask), (gray > brute_force_otsu(gray[:, :20])).astype(np.uint8))
    local = binarise(gray, mask, block_px=8)
    np.testing.assert_array_equal(local, (gray > local_otsu_levels(gray, 8, mask)).astype(np.uint8))


def test_every_binarise_path_gives_uint8_and_a_one_row_image_has_levels() -> None:
    gray = textured(np.random.default_rng(6), (24, 30))
    mask = np.ones(gray.shape, np.uint8)
    for out in (binarise(gray), binarise(gray, mask), binarise(gray, block_px=8), binarise(gray, mask, 8)):
        assert out.dtype == np.uint8 and out.shape == gray.shape
    row = gray[:1]  # one centre along the rows
    np.testing.assert_allclose(local_otsu_levels(row, 8), reference_levels(row, 8), rtol=0, atol=LEVEL_ATOL)
