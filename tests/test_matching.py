"""Edge-map correlation: search windows, peak location, rejection and covariance on synthetic maps."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from harness.vision import matching
from harness.vision.matching import (
    MATCHERS,
    MatchConfig,
    Matcher,
    MatchResult,
    SearchWindow,
    match,
    search_window,
)

MAP_SIZE = 1000
TEMPLATE_SHAPE = (200, 260)  # rows, cols
TRUE_COL, TRUE_ROW = 410, 290  # top-left corner of the cut-out template, map px
SUBPIXEL_TOL_PX = 0.15
_KERNEL = np.ones((3, 3), np.uint8)


def _edges(field: np.ndarray) -> np.ndarray:
    """Binary (0/1) inner boundary of the region where the field is positive."""
    inside = (field > 0).astype(np.uint8)
    return inside - cv2.erode(inside, _KERNEL)


@pytest.fixture(scope="module")
def field() -> np.ndarray:
    """A smooth random field (float32, MAP_SIZE^2); its zero contours are the map's edges."""
    noise = np.random.default_rng(7).standard_normal((MAP_SIZE, MAP_SIZE)).astype(np.float32)
    return cv2.GaussianBlur(noise, (0, 0), 5.0)


@pytest.fixture(scope="module")
def map_edges(field: np.ndarray) -> np.ndarray:
    return _edges(field)


def _cut(image: np.ndarray, col: int = TRUE_COL, row: int = TRUE_ROW, shape=TEMPLATE_SHAPE) -> np.ndarray:
    return image[row : row + shape[0], col : col + shape[1]].copy()


def _match_near(
    map_edges: np.ndarray,
    template: np.ndarray,
    config: MatchConfig,
    col: float = TRUE_COL,
    row: float = TRUE_ROW,
    sigma_px: float = 5.0,
    mask: np.ndarray | None = None,
) -> MatchResult:
    """Match with the prediction at (col, row) and a window of +-3 sigma."""
    window = search_window(col, row, template.shape, sigma_px, map_edges.shape)
    assert window is not None
    return match(map_edges, template, mask, window, col, row, config)


def _jitter(edges: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """Move a fraction of the edge pixels by up to one pixel in each axis: a blurrier template."""
    rng = np.random.default_rng(seed)
    rows, cols = np.nonzero(edges)
    moved = rng.random(rows.size) < fraction
    rows[moved] += rng.integers(-1, 2, moved.sum())
    cols[moved] += rng.integers(-1, 2, moved.sum())
    out = np.zeros_like(edges)
    out[np.clip(rows, 0, edges.shape[0] - 1), np.clip(cols, 0, edges.shape[1] - 1)] = 1
    return out


def test_search_window_is_centred_and_grows_with_sigma() -> None:
    window = search_window(500.0, 400.0, (100, 200), 10.0, (2000, 2000))
    assert window == SearchWindow(col0=470, row0=370, width=2 * 30 + 200, height=2 * 30 + 100)
    wider = search_window(500.0, 400.0, (100, 200), 20.0, (2000, 2000))
    assert wider == SearchWindow(col0=440, row0=340, width=2 * 60 + 200, height=2 * 60 + 100)
    # a sub-pixel prediction: every top-left position within +-margin is covered, centred to 1/2 px
    off = search_window(500.4, 400.6, (100, 200), 10.0, (2000, 2000))
    assert off is not None
    col_hi, row_hi = off.col0 + off.width - 200, off.row0 + off.height - 100
    assert off.col0 <= 500.4 - 30 and col_hi >= 500.4 + 30
    assert off.row0 <= 400.6 - 30 and row_hi >= 400.6 + 30
    assert abs((off.col0 + col_hi) / 2 - 500.4) <= 0.5 and abs((off.row0 + row_hi) / 2 - 400.6) <= 0.5


def test_search_window_is_clipped_to_margins_and_map() -> None:
    assert search_window(500.0, 400.0, (100, 200), 0.0, (2000, 2000)) == SearchWindow(496, 396, 208, 108)
    for huge in (1e6, np.inf):
        assert search_window(1000.0, 1000.0, (100, 200), huge, (3000, 3000)) == SearchWindow(
            600, 600, 800 + 200, 800 + 100
        )
    near_edge = search_window(10.0, 1890.0, (100, 200), 10.0, (2000, 2000))  # top-left row at most 1900
    assert near_edge == SearchWindow(col0=0, row0=1860, width=40 + 200, height=40 + 100)
    assert search_window(10.0, 10.0, (100, 2001), 10.0, (2000, 2000)) is None  # template wider than map
    assert search_window(-500.0, 10.0, (100, 200), 10.0, (2000, 2000)) is None  # prediction far off the map


@pytest.mark.parametrize("matcher", MATCHERS)
def test_recovers_an_integer_shift(map_edges: np.ndarray, matcher: Matcher) -> None:
    template = _cut(map_edges)
    predicted = (TRUE_COL - 7.0, TRUE_ROW + 5.0)
    result = _match_near(map_edges, template, MatchConfig(matcher=matcher), *predicted)
    assert result.accepted, result.reason
    assert (round(result.col), round(result.row)) == (TRUE_COL, TRUE_ROW)
    assert result.col == pytest.approx(TRUE_COL, abs=0.05) and result.row == pytest.approx(TRUE_ROW, abs=0.05)
    assert result.shift_px == pytest.approx((7.0, -5.0), abs=0.05)
    assert result.curvature[0] > 0 and result.curvature[1] > 0


@pytest.mark.parametrize("matcher", MATCHERS)
@pytest.mark.parametrize("shift", [(0.3, -0.4), (-0.45, 0.35), (3.4, -2.6)])
def test_recovers_a_subpixel_shift(
    field: np.ndarray, map_edges: np.ndarray, matcher: Matcher, shift: tuple[float, float]
) -> None:
    """The template samples the field at (x + col + dcol, y + row + drow).

    So its edges lie at (col + dcol, row + drow) in the map, between the map's pixels.
    """
    true_col, true_row = TRUE_COL + shift[0], TRUE_ROW + shift[1]
    to_map = np.array([[1.0, 0.0, true_col], [0.0, 1.0, true_row]])
    rows, cols = TEMPLATE_SHAPE
    sampled = cv2.warpAffine(field, to_map, (cols, rows), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP)
    result = _match_near(map_edges, _edges(sampled), MatchConfig(matcher=matcher))
    assert result.accepted, result.reason
    assert result.col == pytest.approx(true_col, abs=SUBPIXEL_TOL_PX)
    assert result.row == pytest.approx(true_row, abs=SUBPIXEL_TOL_PX)


@pytest.mark.parametrize("matcher", MATCHERS)
def test_true_position_outside_the_window_is_rejected(map_edges: np.ndarray, matcher: Matcher) -> None:
    template = _cut(map_edges)
    config = MatchConfig(matcher=matcher)
    margin = 20  # sigma 20/3 px
    # just outside: the flank of the true peak reaches into the window and tops out on its border
    near = _match_near(map_edges, template, config, TRUE_COL + margin + 3, TRUE_ROW, margin / 3)
    assert not near.accepted and "peak on the search border" in near.reason
    # far outside: the best of the unrelated positions inside is a weak peak
    far = _match_near(map_edges, template, config, TRUE_COL + margin + 100, TRUE_ROW, margin / 3)
    assert not far.accepted and "border" not in far.reason and "weak peak" in far.reason
    assert abs(far.col - TRUE_COL) > 50


@pytest.mark.parametrize("side", ["left", "right", "top", "bottom"])
def test_a_peak_on_any_border_of_an_oblong_window_is_rejected(map_edges: np.ndarray, side: str) -> None:
    """The border test checks each axis against its own extent: in a window 41 positions wide and 11
    tall (or the reverse), the true position 3 px beyond any side tops out on that side's border."""
    template = _cut(map_edges)
    th, tw = template.shape
    long, short, beyond = 41, 11, 3
    wide = side in ("top", "bottom")  # the window is long along the border the peak lies on
    cols, rows = (long, short) if wide else (short, long)
    col0 = TRUE_COL - cols // 2 if wide else (TRUE_COL + beyond if side == "left" else TRUE_COL - beyond - cols + 1)
    row0 = TRUE_ROW - rows // 2 if not wide else (TRUE_ROW + beyond if side == "top" else TRUE_ROW - beyond - rows + 1)
    window = SearchWindow(col0, row0, cols + tw - 1, rows + th - 1)
    result = match(map_edges, template, None, window, float(TRUE_COL), float(TRUE_ROW), MatchConfig())
    assert result.surface is not None and result.surface.shape == (rows, cols)
    assert not result.accepted and "peak on the search border" in result.reason


@pytest.mark.parametrize("matcher", MATCHERS)
def test_repetitive_pattern_is_ambiguous(matcher: Matcher) -> None:
    grid = np.zeros((600, 600), np.uint8)
    for y in range(0, 600, 24):
        for x in range(0, 600, 24):
            cv2.rectangle(grid, (x + 4, y + 4), (x + 15, y + 15), 1, 1)
    template = grid[200:400, 200:460].copy()
    result = _match_near(grid, template, MatchConfig(matcher=matcher), 203.0, 197.0, sigma_px=15.0)
    assert not result.accepted
    assert result.peak == pytest.approx(1.0, abs=1e-6)  # the pattern itself matches perfectly ...
    assert result.peak_ratio == pytest.approx(1.0, abs=1e-6)  # ... and so does every other period
    assert "ambiguous peak (ratio 1 < 1.2)" in result.reason


@pytest.mark.parametrize("matcher", MATCHERS)
def test_a_straight_edge_is_rejected(matcher: Matcher) -> None:
    """A single straight edge fixes only one axis (the aperture problem): a ridge, no peak along it."""
    lines = np.zeros((600, 600), np.uint8)
    cv2.line(lines, (0, 300), (599, 300), 1)
    template = lines[250:350, 200:400].copy()
    result = _match_near(lines, template, MatchConfig(matcher=matcher), 200.0, 250.0, sigma_px=5.0)
    assert not result.accepted
    assert result.row == 250.0 and result.peak_ratio == 1.0  # found across the edge, not along it


@pytest.mark.parametrize(
    ("cross", "gradient_col", "reason"),
    [(0.225, 0.0, "flat surface"), (0.19, 0.02, "ridge, not a peak"), (0.05, 0.02, "")],
)
def test_peak_shape_rules(
    map_edges: np.ndarray, monkeypatch: pytest.MonkeyPatch, cross: float, gradient_col: float, reason: str
) -> None:
    """Hessian not negative definite -> flat surface; Newton step beyond 1 px -> ridge; else a peak."""
    surface = np.zeros((9, 9), np.float32)
    surface[3:6, 3:6] = [
        [0.95, 0.9, 0.95 - 2 * cross],
        [0.9 - gradient_col, 1.0, 0.9 + gradient_col],
        [0.95 - 2 * cross, 0.9, 0.95],
    ]
    monkeypatch.setattr(matching, "_score_surface", lambda *_: surface)
    result = _match_near(map_edges, _cut(map_edges), MatchConfig(), sigma_px=0.0)  # a 9 x 9 surface
    assert result.curvature == pytest.approx((0.2, 0.2))
    assert result.reason.startswith(reason) and result.accepted == (reason == "")


def test_second_peak_is_a_local_maximum_outside_the_exclusion_radius(
    map_edges: np.ndarray, monkeypatch: pytest.MonkeyPatch
) -> None:
    rows, cols = np.mgrid[:21, :21]
    surface = (1.0 - 0.05 * np.hypot(cols - 10, rows - 10)).astype(np.float32)  # a cone around (10, 10)
    surface[10, 13] = 0.95  # a bump inside the 5 px exclusion radius: part of the main peak
    surface[10, 2] = 0.65  # a bump outside it, lower than the cone's flank just outside the radius
    monkeypatch.setattr(matching, "_score_surface", lambda *_: surface)
    config = MatchConfig(exclusion_px=5)
    result = _match_near(map_edges, _cut(map_edges), config, sigma_px=10.0 / 3.0)  # a 21 x 21 surface
    assert result.peak_ratio == pytest.approx(1.0 / 0.65)


@pytest.mark.parametrize("matcher", MATCHERS)
def test_featureless_template_is_rejected(map_edges: np.ndarray, matcher: Matcher) -> None:
    config = MatchConfig(matcher=matcher)
    sparse = np.zeros(TEMPLATE_SHAPE, np.uint8)
    sparse[10, 10 : 10 + config.min_template_edges - 1] = 1
    for template in (np.zeros(TEMPLATE_SHAPE, np.uint8), sparse):
        result = _match_near(map_edges, template, config)
        assert not result.accepted and result.reason.startswith("featureless frame")
        assert not result.surface.any()
        assert np.all(np.linalg.eigvalsh(result.covariance_px2) > 1.0)  # no information, but not singular


@pytest.mark.parametrize("matcher", MATCHERS)
def test_mask_excludes_the_outside_of_a_rotated_footprint(map_edges: np.ndarray, matcher: Matcher) -> None:
    rows, cols = TEMPLATE_SHAPE
    mask = np.zeros(TEMPLATE_SHAPE, np.uint8)
    quad = cv2.boxPoints(((cols / 2, rows / 2), (cols * 0.7, rows * 0.6), 25.0))
    cv2.fillConvexPoly(mask, quad.astype(np.int32), 1)
    garbage = (np.random.default_rng(3).random(TEMPLATE_SHAPE) < 0.3).astype(np.uint8)
    template = np.where(mask == 1, _cut(map_edges), garbage).astype(np.uint8)
    config = MatchConfig(matcher=matcher)
    masked = _match_near(map_edges, template, config, mask=mask)
    assert masked.accepted, masked.reason
    assert masked.col == pytest.approx(TRUE_COL, abs=0.05) and masked.row == pytest.approx(TRUE_ROW, abs=0.05)
    assert masked.peak == pytest.approx(1.0, abs=1e-6)  # inside the footprint it is an exact cut-out
    unmasked = _match_near(map_edges, template, config)
    assert unmasked.peak < 0.5  # the garbage edges count when the mask is not given


def test_ccorr_peak_is_one_for_an_exact_cutout(map_edges: np.ndarray) -> None:
    template = _cut(map_edges)
    result = _match_near(map_edges, template, MatchConfig(matcher="ccorr"))
    assert result.peak == 1.0
    # elsewhere the score is the fraction of template edges on map edges: at most 1
    assert result.surface.max() == 1.0 and result.surface.min() >= 0.0
    col, row = round(result.col) - 3, round(result.row) + 2  # a position 3 px left, 2 px down
    window = search_window(TRUE_COL, TRUE_ROW, template.shape, 5.0, map_edges.shape)
    assert window is not None
    hits = np.count_nonzero(template & _cut(map_edges, col, row))
    expected = hits / np.count_nonzero(template)
    assert result.surface[row - window.row0, col - window.col0] == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("matcher", MATCHERS)
def test_covariance_is_larger_for_a_blurrier_peak(map_edges: np.ndarray, matcher: Matcher) -> None:
    shape = (80, 80)
    clean = _cut(map_edges, shape=shape)
    # a +-4 px window and a 6 px exclusion leave no second peak: no ratio inflation (ratio inf)
    config = MatchConfig(matcher=matcher, exclusion_px=6, min_template_edges=50)
    results = [
        _match_near(map_edges, template, config, sigma_px=0.0)
        for template in (clean, _jitter(clean, 0.3, seed=1), _jitter(clean, 0.7, seed=2))
    ]
    assert all(r.accepted for r in results), [r.reason for r in results]
    assert all(r.peak_ratio == np.inf for r in results)
    # an exact cut-out is a perfect peak: only the one-pixel quantisation floor is left
    np.testing.assert_allclose(results[0].covariance_px2, np.eye(2) / 12.0, atol=1e-12)
    curvatures = [min(r.curvature) for r in results]
    sizes = [np.linalg.eigvalsh(r.covariance_px2) for r in results]
    assert curvatures[0] > curvatures[1] > curvatures[2]
    assert np.all(sizes[0] < sizes[1]) and np.all(sizes[1] < sizes[2])
    for r in results:
        assert np.all(np.linalg.eigvalsh(r.covariance_px2) >= 1.0 / 12.0 - 1e-12)


@pytest.mark.parametrize("matcher", MATCHERS)
def test_covariance_is_inflated_by_a_close_second_peak(map_edges: np.ndarray, matcher: Matcher) -> None:
    template = _jitter(_cut(map_edges, shape=(80, 80)), 0.3, seed=1)
    config = MatchConfig(matcher=matcher, exclusion_px=6, min_template_edges=50)
    alone = _match_near(map_edges, template, config, sigma_px=0.0)
    with_rivals = _match_near(map_edges, template, config, sigma_px=20.0)
    assert alone.peak_ratio == np.inf and np.isfinite(with_rivals.peak_ratio) and with_rivals.accepted
    assert (with_rivals.col, with_rivals.row) == (alone.col, alone.row)
    ratio = with_rivals.peak_ratio
    np.testing.assert_allclose(with_rivals.covariance_px2, ratio / (ratio - 1.0) * alone.covariance_px2)


@pytest.mark.parametrize("with_mask", [False, True])
def test_surfaces_equal_opencv_match_template(with_mask: bool) -> None:
    rng = np.random.default_rng(11)
    patch = (rng.random((90, 110)) < 0.15).astype(np.uint8)
    template = (rng.random((40, 50)) < 0.2).astype(np.uint8)
    mask = (rng.random(template.shape) < 0.8).astype(np.uint8) if with_mask else None
    window = SearchWindow(0, 0, 110, 90)
    as_float = {"image": patch.astype(np.float32), "templ": template.astype(np.float32)}
    mask_f = None if mask is None else mask.astype(np.float32)
    valid = template if mask is None else template * mask

    ccorr = match(patch, template, mask, window, 0.0, 0.0, MatchConfig(matcher="ccorr"))
    expected = cv2.matchTemplate(as_float["image"], valid.astype(np.float32), cv2.TM_CCORR)
    np.testing.assert_allclose(ccorr.surface * np.count_nonzero(valid), expected, atol=1e-3)

    ncc = match(patch, template, mask, window, 0.0, 0.0, MatchConfig(matcher="ncc"))
    expected = cv2.matchTemplate(**as_float, method=cv2.TM_CCOEFF_NORMED, mask=mask_f)
    np.testing.assert_allclose(ncc.surface, expected, atol=1e-5)


def test_config_defaults_and_validation() -> None:
    assert MatchConfig(matcher="ccorr").peak_threshold == 0.25
    assert MatchConfig(matcher="ncc").peak_threshold == 0.05
    assert MatchConfig(matcher="ccorr", min_peak=0.5).peak_threshold == 0.5
    # the boundaries are part of the contract: each edge value on its allowed side is accepted ...
    for edge in ({"min_peak": 1.0}, {"min_peak": 1e-9}, {"min_peak_ratio": 1.0 + 1e-9}, {"exclusion_px": 1}):
        MatchConfig(**edge)
    MatchConfig(min_template_edges=1)
    # ... and each one just past it is refused with a message naming the field
    bad_values = {
        "matcher": "sad",
        "min_peak_ratio": 1.0,
        "min_peak": 0.0,
        "exclusion_px": 0,
        "min_template_edges": 0,
    }
    for field, value in [*bad_values.items(), ("min_peak", 1.0 + 1e-9), ("min_peak", -0.1)]:
        with pytest.raises(ValueError, match=field) as error:
            MatchConfig(**{field: value})
        assert repr(value) in str(error.value) or str(value) in str(error.value)


def test_match_rejects_bad_inputs(map_edges: np.ndarray) -> None:
    template = _cut(map_edges)
    window = search_window(TRUE_COL, TRUE_ROW, template.shape, 5.0, map_edges.shape)
    assert window is not None
    config = MatchConfig()
    with pytest.raises(ValueError, match="uint8"):
        match(map_edges, template.astype(np.float32), None, window, TRUE_COL, TRUE_ROW, config)
    with pytest.raises(ValueError, match="mask"):
        match(map_edges, template, np.ones((3, 3), np.uint8), window, TRUE_COL, TRUE_ROW, config)
    outside = SearchWindow(MAP_SIZE - 100, 0, 300, 300)
    with pytest.raises(ValueError, match="inside the map"):
        match(map_edges, template, None, outside, TRUE_COL, TRUE_ROW, config)


def _brute_force_masked(
    patch: np.ndarray, template: np.ndarray, mask: np.ndarray, valid: np.ndarray, matcher: Matcher
) -> np.ndarray:
    """Scores by their definition, position by position: only pixels valid in the mask and the map."""
    h, w = template.shape
    out = np.zeros((patch.shape[0] - h + 1, patch.shape[1] - w + 1))
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            both = (mask != 0) & (valid[i : i + h, j : j + w] != 0)
            if both.sum() < matching.MIN_VALID_OVERLAP * np.count_nonzero(mask):
                continue
            t = template[both].astype(float)
            m = patch[i : i + h, j : j + w][both].astype(float)
            if matcher == "ccorr":
                out[i, j] = (t * m).sum() / t.sum() if t.sum() > 0 else 0.0
            elif t.std() > 0 and m.std() > 0:
                out[i, j] = np.corrcoef(t, m)[0, 1]
    return out


@pytest.mark.parametrize("matcher", MATCHERS)
@pytest.mark.parametrize("seed", [0, 2])
def test_masked_map_surfaces_equal_brute_force(matcher: Matcher, seed: int) -> None:
    rng = np.random.default_rng(seed)
    blobs = cv2.GaussianBlur(rng.standard_normal((60, 70)), (0, 0), 4.0)
    valid = (blobs > -0.5 * blobs.std()).astype(np.uint8)  # about 40 % invalid, in blobs
    patch = (rng.random((60, 70)) < 0.2).astype(np.uint8) * valid
    template = (rng.random((22, 26)) < 0.25).astype(np.uint8)
    mask = (rng.random(template.shape) < 0.85).astype(np.uint8)
    window = SearchWindow(0, 0, 70, 60)
    result = match(patch, template, mask, window, 0.0, 0.0, MatchConfig(matcher), map_valid=valid)
    expected = _brute_force_masked(patch, template * mask, mask, valid, matcher)
    assert 0 < np.count_nonzero(expected == 0.0) < expected.size  # some positions lack valid overlap
    np.testing.assert_allclose(result.surface, expected, atol=1e-5)


@pytest.mark.parametrize("matcher", MATCHERS)
def test_an_all_valid_map_mask_changes_nothing(map_edges: np.ndarray, matcher: Matcher) -> None:
    template = _jitter(_cut(map_edges), 0.3, 2)
    window = search_window(TRUE_COL, TRUE_ROW, template.shape, 5.0, map_edges.shape)
    assert window is not None
    plain = match(map_edges, template, None, window, TRUE_COL, TRUE_ROW, MatchConfig(matcher))
    valid = np.ones_like(map_edges)
    valid[:50] = 0  # invalid rows far from the window: the window itself is wholly valid
    masked = match(map_edges, template, None, window, TRUE_COL, TRUE_ROW, MatchConfig(matcher), map_valid=valid)
    np.testing.assert_array_equal(masked.surface, plain.surface)
    assert (masked.col, masked.row, masked.reason) == (plain.col, plain.row, plain.reason)
    with pytest.raises(ValueError, match="map_valid"):
        match(map_edges, template, None, window, 0.0, 0.0, MatchConfig(matcher), map_valid=valid[:-1])
