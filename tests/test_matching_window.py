"""Search windows and degenerate score surfaces (aimed at mutants that survived tests/test_matching.py)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from harness.vision.matching import MatchConfig, SearchWindow, match, search_window

MESSAGE = r"need sigma_px >= 0, n_sigma > 0 and 0 <= min_margin_px <= max_margin_px; got "


def test_search_window_arguments_are_checked_one_by_one() -> None:
    ok = {"n_sigma": 3.0, "min_margin_px": 4, "max_margin_px": 400}
    for col, row in ((math.nan, 10.0), (10.0, math.inf)):
        with pytest.raises(ValueError, match=r"predicted position \(.*\) is not finite"):
            search_window(col, row, (10, 10), 1.0, (100, 100))
    for bad in ({"sigma_px": -0.1}, {"n_sigma": 0.0}, {"min_margin_px": -1}, {"min_margin_px": 5, "max_margin_px": 4}):
        args = {"sigma_px": 1.0, **ok, **bad}
        sigma = args.pop("sigma_px")
        with pytest.raises(ValueError, match=MESSAGE):
            search_window(50.0, 50.0, (10, 10), sigma, (100, 100), **args)
    # the edges of what is allowed
    assert search_window(50.0, 50.0, (10, 10), 1.0, (100, 100), n_sigma=0.5) == SearchWindow(46, 46, 18, 18)
    assert search_window(50.0, 50.0, (10, 10), 0.0, (100, 100), min_margin_px=0) == SearchWindow(50, 50, 10, 10)
    assert search_window(50.0, 50.0, (10, 10), 9.0, (100, 100), min_margin_px=4, max_margin_px=4) == SearchWindow(
        46, 46, 18, 18
    )


def test_search_window_is_clipped_at_zero_and_may_hold_a_single_position() -> None:
    assert search_window(2.0, 3.0, (10, 10), 0.0, (100, 100)) == SearchWindow(0, 0, 16, 17)
    # template as large as the map: the one position (0, 0)
    assert search_window(0.0, 0.0, (20, 30), 1.0, (20, 30)) == SearchWindow(0, 0, 30, 20)
    assert search_window(0.0, 0.0, (20, 30), 1.0, (20, 29)) is None


@pytest.mark.parametrize("with_mask", [False, True])
def test_surfaces_of_a_tall_window_equal_opencv(with_mask: bool) -> None:
    """A window far taller than wide: the transform size is taken per axis."""
    rng = np.random.default_rng(21)
    patch = (rng.random((150, 40)) < 0.15).astype(np.uint8)
    template = (rng.random((30, 20)) < 0.2).astype(np.uint8)
    mask = (rng.random(template.shape) < 0.8).astype(np.uint8) if with_mask else None
    valid = template if mask is None else template * mask
    window = SearchWindow(0, 0, 40, 150)
    ccorr = match(patch, template, mask, window, 0.0, 0.0, MatchConfig(matcher="ccorr", min_template_edges=10))
    expected = cv2.matchTemplate(patch.astype(np.float32), valid.astype(np.float32), cv2.TM_CCORR)
    np.testing.assert_allclose(ccorr.surface * np.count_nonzero(valid), expected, atol=1e-3)


def test_ncc_is_zero_where_the_map_is_constant() -> None:
    """Pearson's r is undefined on a constant patch: the surface holds 0 there, float32, no NaN."""
    patch = np.zeros((60, 60), np.uint8)
    patch[:, 40:] = (np.random.default_rng(2).random((60, 20)) < 0.3).astype(np.uint8)
    template = (np.random.default_rng(3).random((20, 20)) < 0.3).astype(np.uint8)
    result = match(patch, template, None, SearchWindow(0, 0, 60, 60), 0.0, 0.0, MatchConfig(min_template_edges=10))
    assert result.surface.dtype == np.float32 and np.isfinite(result.surface).all()
    assert np.all(result.surface[:, :20] == 0.0)  # positions whose patch is all zero
    assert np.any(result.surface[:, 30:] != 0.0)
