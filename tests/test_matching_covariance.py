"""Matching: the covariance formula itself, exactly (aimed at mutants that survived tests/test_matching.py)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from harness.vision.matching import MATCHERS, MatchConfig, Matcher

from .test_matching import MAP_SIZE, _cut, _edges, _jitter, _match_near


@pytest.fixture(scope="module")
def map_edges() -> np.ndarray:
    """The map of tests/test_matching.py: edges of a smooth random field."""
    noise = np.random.default_rng(7).standard_normal((MAP_SIZE, MAP_SIZE)).astype(np.float32)
    return _edges(cv2.GaussianBlur(noise, (0, 0), 5.0))


@pytest.mark.parametrize("matcher", MATCHERS)
def test_covariance_is_the_documented_laplace_term_plus_the_pixel_floor(
    map_edges: np.ndarray, matcher: Matcher
) -> None:
    """C = r / (r - 1) [(1 - p^2) / (n p) (-H)^-1 + I / 12], H the central-difference Hessian of the
    surface at the integer peak (cross term from the diagonals), n the template's edge pixels. Both
    sides are double-precision evaluations of the same expression: rtol 1e-9."""
    template = _jitter(_cut(map_edges, shape=(80, 80)), 0.7, seed=2)
    config = MatchConfig(matcher=matcher, exclusion_px=6, min_template_edges=50)
    for sigma in (0.0, 20.0):  # alone (r = inf) and with rivals (finite r)
        r = _match_near(map_edges, template, config, sigma_px=sigma)
        assert r.accepted, r.reason
        i_row, i_col = np.unravel_index(int(np.argmax(r.surface)), r.surface.shape)
        z = r.surface[i_row - 1 : i_row + 2, i_col - 1 : i_col + 2].astype(np.float64)
        h_cc = z[1, 2] - 2 * z[1, 1] + z[1, 0]
        h_rr = z[2, 1] - 2 * z[1, 1] + z[0, 1]
        h_cr = (z[2, 2] - z[2, 0] - z[0, 2] + z[0, 0]) / 4
        hessian = np.array([[h_cc, h_cr], [h_cr, h_rr]])
        p, n = r.peak, int(np.count_nonzero(template))
        inflation = 1.0 if np.isinf(r.peak_ratio) else r.peak_ratio / (r.peak_ratio - 1.0)
        expected = inflation * ((1 - p**2) / (n * p) * np.linalg.inv(-hessian) + np.eye(2) / 12)
        np.testing.assert_allclose(r.covariance_px2, expected, rtol=1e-9)
        assert r.curvature == pytest.approx((-h_cc, -h_rr), rel=1e-12)
        # and the fit term is not negligible here: it moves C by more than the tolerance
        assert np.abs(expected / inflation - np.eye(2) / 12).max() > 1e-6
