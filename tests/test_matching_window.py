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


def test_a_featureless_frame_is_rejected_with_no_information() -> None:
    """Fewer template edges than min_template_edges: the predicted position, zero scores, and the
    covariance of a position uniform over the window's positions, diag(n_cols^2, n_rows^2) / 12."""
    rng = np.random.default_rng(4)
    map_edges = (rng.random((80, 90)) < 0.2).astype(np.uint8)
    template = np.zeros((20, 30), np.uint8)
    template[5, 3:12] = 1  # 9 edge pixels
    window = SearchWindow(10, 5, 50, 60)  # 41 x 21 top-left positions (rows x cols)
    result = match(map_edges, template, None, window, 31.5, 22.25, MatchConfig(min_template_edges=10))
    assert (result.col, result.row, result.shift_px) == (31.5, 22.25, (0.0, 0.0))
    assert (result.peak, result.peak_ratio, result.curvature, result.accepted) == (0.0, 1.0, (0.0, 0.0), False)
    assert result.reason == "featureless frame (9 template edges < 10)"
    assert result.surface.shape == (41, 21) and result.surface.dtype == np.float32 and not result.surface.any()
    np.testing.assert_array_equal(result.covariance_px2, np.diag([21**2 / 12.0, 41**2 / 12.0]))
    enough = match(map_edges, template, None, window, 31.5, 22.25, MatchConfig(min_template_edges=9))
    assert "featureless" not in enough.reason and enough.surface.any()


def test_a_peak_on_the_border_is_rejected_with_no_information() -> None:
    rng = np.random.default_rng(5)
    map_edges = (rng.random((100, 100)) < 0.2).astype(np.uint8)
    template = map_edges[30:60, 40:70].copy()
    window = SearchWindow(40, 30, 45, 40)  # the true position (40, 30) is the window's corner
    result = match(map_edges, template, None, window, 45.0, 35.0, MatchConfig())
    assert not result.accepted and "peak on the search border" in result.reason
    assert (result.col, result.row) == (40.0, 30.0) and result.shift_px == (-5.0, -5.0)
    assert all(math.isnan(c) for c in result.curvature)
    assert result.surface.shape == (11, 16)
    np.testing.assert_array_equal(result.covariance_px2, np.diag([16**2 / 12.0, 11**2 / 12.0]))


@pytest.mark.parametrize("name", ["map_edges", "template_edges", "template_mask", "map_valid"])
def test_each_image_is_checked_by_name(name: str) -> None:
    images = {
        "map_edges": np.zeros((40, 40), np.uint8),
        "template_edges": np.zeros((10, 10), np.uint8),
        "template_mask": np.ones((10, 10), np.uint8),
        "map_valid": np.ones((40, 40), np.uint8),
    }
    images[name] = images[name].astype(bool)
    with pytest.raises(ValueError, match=f"^{name} must be a 2-D uint8 array, got bool"):
        match(
            images["map_edges"], images["template_edges"], images["template_mask"], SearchWindow(0, 0, 40, 40),
            0.0, 0.0, MatchConfig(), map_valid=images["map_valid"],
        )  # fmt: skip
