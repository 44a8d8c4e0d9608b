"""Search windows and degenerate score surfaces (aimed at mutants that survived tests/test_matching.py)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from harness.vision import matching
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


# --- the peak logic on designed surfaces (the score surface replaced) -----------------------------


def designed(monkeypatch: pytest.MonkeyPatch, surface: np.ndarray, config: MatchConfig):
    """match() on a 5 x 5 surface of our own (template 10 x 10 in a 14 x 14 window at (20, 30))."""
    monkeypatch.setattr(matching, "_score_surface", lambda *args: surface.astype(np.float32))
    map_edges = np.zeros((60, 60), np.uint8)
    template = np.ones((10, 10), np.uint8)
    return match(map_edges, template, None, SearchWindow(20, 30, 14, 14), 22.0, 32.0, config)


def quadratic_peak(g: tuple[float, float], h: tuple[float, float, float], at: tuple[int, int] = (2, 2)) -> np.ndarray:
    """A surface whose 3 x 3 neighbourhood of ``at`` (row, col) has central-difference gradient g (col,
    row) and Hessian (h_cc, h_rr, h_cr), value 1 at ``at``; 0 elsewhere."""
    (gc, gr), (hcc, hrr, hcr) = g, h
    z = np.zeros((5, 5))
    r, c = at
    z[r, c] = 1.0
    z[r, c + 1], z[r, c - 1] = 1.0 + gc + hcc / 2, 1.0 - gc + hcc / 2
    z[r + 1, c], z[r - 1, c] = 1.0 + gr + hrr / 2, 1.0 - gr + hrr / 2
    z[r + 1, c + 1] = z[r - 1, c - 1] = 0.05 + hcr  # below the centre for |hcr| < 0.95
    z[r + 1, c - 1] = z[r - 1, c + 1] = 0.05 - hcr
    return z


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_summit_between_half_and_one_pixel_away_is_clamped_to_half(
    monkeypatch: pytest.MonkeyPatch, sign: float
) -> None:
    """Hessian [[-1, 0.9], [0.9, -1]] and gradient 0.08 (1, 1): the Newton step is 0.08 / (1 - 0.9) = 0.8 px
    per axis, clamped to 0.5: the peak straddles two pixels, accepted."""
    surface = quadratic_peak((0.08 * sign, 0.08 * sign), (-1.0, -1.0, 0.9 / 1.0))
    r = designed(monkeypatch, surface, MatchConfig(matcher="ccorr", min_peak_ratio=1.01))
    assert r.accepted, r.reason
    assert (r.col, r.row) == pytest.approx((22.0 + 0.5 * sign, 32.0 + 0.5 * sign), abs=1e-6)


def test_peaks_next_to_the_border_are_interior_and_on_it_are_not(monkeypatch: pytest.MonkeyPatch) -> None:
    config = MatchConfig(matcher="ccorr", min_peak_ratio=1.01)
    for at in ((1, 1), (3, 3), (1, 3), (3, 1)):
        r = designed(monkeypatch, quadratic_peak((0.0, 0.0), (-1.0, -1.0, 0.0), at), config)
        assert r.accepted, (at, r.reason)
        assert (r.col, r.row) == pytest.approx((20.0 + at[1], 30.0 + at[0]), abs=1e-6)
    for at in ((0, 2), (4, 2), (2, 0), (2, 4), (4, 4)):
        z = np.zeros((5, 5))
        z[at] = 1.0
        r = designed(monkeypatch, z, config)
        assert not r.accepted and "peak on the search border" in r.reason, at


def test_peak_and_ratio_thresholds_are_inclusive(monkeypatch: pytest.MonkeyPatch) -> None:
    """A peak equal to min_peak passes, and a ratio equal to min_peak_ratio passes (values exact in
    float32: 0.25, 1.0 / 0.5)."""
    quarter = quadratic_peak((0.0, 0.0), (-1.0, -1.0, 0.0)) * 0.25
    assert designed(monkeypatch, quarter, MatchConfig(matcher="ccorr", min_peak=0.25, min_peak_ratio=1.01)).accepted
    two = quadratic_peak((0.0, 0.0), (-1.0, -1.0, 0.0))
    two[4, 4] = 0.5  # a second local maximum beyond the exclusion radius
    r = designed(monkeypatch, two, MatchConfig(matcher="ccorr", min_peak_ratio=2.0, exclusion_px=2))
    assert r.peak_ratio == 2.0 and r.accepted, r.reason


def test_windows_must_lie_inside_the_map_and_hold_the_template() -> None:
    map_edges = np.zeros((40, 60), np.uint8)
    template = np.ones((10, 12), np.uint8)
    config = MatchConfig(min_template_edges=1)
    assert match(map_edges, template, None, SearchWindow(0, 30, 12, 10), 0, 0, config).surface.shape == (1, 1)
    for bad in (SearchWindow(0, 31, 12, 10), SearchWindow(49, 0, 12, 10), SearchWindow(0, 0, 12, 9),
                SearchWindow(0, 0, 11, 10), SearchWindow(0, 0, 11, 9)):  # fmt: skip
        with pytest.raises(ValueError, match="must lie inside the map"):
            match(map_edges, template, None, bad, 0, 0, config)


def test_surfaces_are_float32_with_or_without_a_map_mask() -> None:
    rng = np.random.default_rng(12)
    map_edges = (rng.random((60, 60)) < 0.2).astype(np.uint8)
    template = map_edges[20:40, 15:35].copy()
    valid = np.ones((60, 60), np.uint8)
    valid[:, :10] = 0
    for matcher in ("ccorr", "ncc"):
        for map_valid in (None, valid):
            r = match(map_edges, template, None, SearchWindow(5, 5, 50, 50), 15, 20, MatchConfig(matcher=matcher),
                      map_valid=map_valid)  # fmt: skip
            assert r.surface.dtype == np.float32 and np.isfinite(r.surface).all(), (matcher, map_valid is None)
