"""Absolute visual localisation: correlate a segmented camera frame with the segmented map.

The paper's matching (its equation 2) is the plain cross-correlation of two segmented (binary edge)
images, ``c(s, t) = sum_x sum_y f(x, y) w(x - s, y - t)``, with ``f`` the segmented map and ``w`` the
segmented camera frame, orthorectified north-up at the map's pixel size (the *template*). The argmax
of ``c`` is the map position of the template. Two scores are offered (:data:`MATCHERS`):

``"ccorr"``
    the paper's plain cross-correlation, divided by the number of template edge pixels: the fraction
    of template edges that land on a map edge (1.0 = every one does).
``"ncc"``
    the normalised cross-correlation coefficient: Pearson's correlation between the template and the
    map patch under the template's validity mask, i.e. OpenCV's ``TM_CCOEFF_NORMED``. For binary
    images it is the phi coefficient; it subtracts the edge densities, so a dense map patch scores
    no better than a sparse one, and unrelated positions score about 0. ``TM_CCORR_NORMED`` (the
    cosine) does not subtract them and gives every patch a positive floor, so it is not used.

Frames and units: all positions are map pixels in OpenCV's convention, ``(col, row)`` with the centre
of the top-left pixel at (0, 0); the position matched is that of the template's *top-left* pixel.
Images are ``(rows, cols)`` arrays; nonzero means edge (mask: nonzero means valid imagery).

The validity mask: the orthorectified footprint is a rotated quad inside the template's bounding box;
outside it the template holds no imagery and must count neither as edge nor as non-edge. In
OpenCV 5.1 ``cv2.matchTemplate`` honours ``mask`` in all six modes (``TM_CCORR`` with a binary mask
equals ``TM_CCORR`` of the masked template), but it is slow on big templates: a 500 x 700 template
inside a 1300 x 1500 window takes about 95 ms in ``TM_CCORR``, 105 ms in ``TM_CCOEFF_NORMED`` and
260 to 430 ms in masked ``TM_CCOEFF_NORMED`` on this project's two-core machine. The same sums are
therefore computed here with ``cv2.dft``: one spectrum of the map window and one per kernel (the
masked template for both matchers, the mask too for "ncc"), 32 to 43 ms for ``"ccorr"`` and 54 to
72 ms for ``"ncc"`` at that size; the tests check the surfaces against ``cv2.matchTemplate``. Binary
inputs make every correlation an integer count, so the transforms' round-off is removed by rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

import cv2
import numpy as np

__all__ = [
    "Matcher",
    "MATCHERS",
    "MIN_VALID_OVERLAP",
    "SearchWindow",
    "search_window",
    "MatchResult",
    "MatchConfig",
    "match",
    "correlation_dft_shape",
]

Matcher = Literal["ccorr", "ncc"]
MATCHERS: tuple[Matcher, ...] = get_args(Matcher)

# Weak-peak thresholds per matcher, when MatchConfig.min_peak is None (rationale there).
_DEFAULT_MIN_PEAK: dict[str, float] = {"ccorr": 0.25, "ncc": 0.05}

# Variance (px^2) of an error uniform over one pixel: the floor of the covariance, for the bias of
# the 3 x 3 quadratic fit on the cone-shaped peaks of thin edges and for the pixel grid itself.
_PIXEL_VAR_PX2 = 1.0 / 12.0

_NEIGHBOURS = np.ones((3, 3), np.uint8)

# With a map validity mask: positions where less than this fraction of the template's mask lies on
# valid map score 0 (too little overlap to grade, and they must not be the peak).
MIN_VALID_OVERLAP = 0.5


@dataclass(frozen=True)
class SearchWindow:
    """A region of the map, in map pixel coordinates.

    OpenCV convention: (col, row), centre of the top-left pixel at (0, 0). ``col0``, ``row0``: the
    region's top-left pixel; ``width``, ``height``: its size in pixels.
    """

    col0: int
    row0: int
    width: int
    height: int


def search_window(
    predicted_col: float,
    predicted_row: float,
    template_shape: tuple[int, int],
    sigma_px: float,
    map_shape: tuple[int, int],
    *,
    n_sigma: float = 3.0,
    min_margin_px: int = 4,
    max_margin_px: int = 400,
) -> SearchWindow | None:
    """Map region to search so that the template's top-left corner can move +-margin around its prediction.

    predicted_col/row: predicted map pixel of the template's TOP-LEFT corner.
    margin = clip(ceil(n_sigma * sigma_px), min_margin_px, max_margin_px), in px.
    Clipped to the map; returns None if nothing of it is left (the template cannot fit inside the map).

    ``template_shape`` and ``map_shape`` are ``(rows, cols)``; ``sigma_px`` is the 1-sigma position
    uncertainty of the prediction in map pixels. The top-left corner may take every integer position
    in ``[floor(predicted - margin), ceil(predicted + margin)]`` that keeps the template on the map, so
    the window is centred on the prediction (to within half a pixel).
    """
    if not (math.isfinite(predicted_col) and math.isfinite(predicted_row)):
        raise ValueError(f"predicted position ({predicted_col}, {predicted_row}) is not finite")
    if not sigma_px >= 0.0 or not n_sigma > 0.0 or not 0 <= min_margin_px <= max_margin_px:
        raise ValueError(
            f"need sigma_px >= 0, n_sigma > 0 and 0 <= min_margin_px <= max_margin_px; got {sigma_px}, "
            f"{n_sigma}, {min_margin_px}, {max_margin_px}"
        )
    wanted = n_sigma * sigma_px  # may be inf: cap before ceil
    margin = max(min_margin_px, math.ceil(min(wanted, max_margin_px)))
    (t_rows, t_cols), (m_rows, m_cols) = template_shape, map_shape
    col_lo = max(math.floor(predicted_col - margin), 0)
    col_hi = min(math.ceil(predicted_col + margin), m_cols - t_cols)
    row_lo = max(math.floor(predicted_row - margin), 0)
    row_hi = min(math.ceil(predicted_row + margin), m_rows - t_rows)
    if col_hi < col_lo or row_hi < row_lo:
        return None
    return SearchWindow(col_lo, row_lo, col_hi - col_lo + t_cols, row_hi - row_lo + t_rows)


@dataclass(frozen=True, eq=False)
class MatchResult:
    """The outcome of one :func:`match`. Positions in map px (col, row); the template's top-left corner.

    ``col``, ``row``: sub-pixel map position of the template's top-left corner (map px).
    ``shift_px``: ``(dcol, drow)`` = found - predicted (px).
    ``peak``: score at the integer peak ("ccorr": hit fraction of the template edges, 1.0 = every
    template edge hit a map edge; "ncc": the correlation coefficient).
    ``peak_ratio``: best peak / best other local maximum farther than ``exclusion_px`` from it
    (>= 1; inf if there is none or it is <= 0; 1.0 for a featureless frame).
    ``curvature``: negative second derivatives of the score surface at the integer peak along col and
    row (score per px^2; > 0 at a true peak; nan when the peak is on the border).
    ``covariance_px2``: (2, 2) covariance of (col, row) in px^2, see :func:`match`.
    ``accepted``: whether the position may be used; ``reason``: "" when accepted, else every reason
    for rejection, joined by "; ".
    ``surface``: the score surface (float32), one value per top-left position in the window:
    ``surface[i, j]`` is the score at map (col0 + j, row0 + i).
    """

    col: float
    row: float
    shift_px: tuple[float, float]
    peak: float
    peak_ratio: float
    curvature: tuple[float, float]
    covariance_px2: np.ndarray
    accepted: bool
    reason: str
    surface: np.ndarray


@dataclass(frozen=True)
class MatchConfig:
    """How to score and when to reject a match.

    ``matcher``: "ccorr" (the paper's plain cross-correlation) or "ncc" (normalised).
    ``min_peak``: weak-peak threshold on the score; None takes the matcher's default, 0.25 for
    "ccorr" (a quarter of the template edges on map edges; random positions hit about the map's edge
    density, 0.05 to 0.3) and 0.05 for "ncc" (unrelated positions score about 0 +- 1/sqrt(template
    pixels)); read it as :attr:`peak_threshold`.
    ``min_peak_ratio``: best peak / second-best below this is ambiguous (must be > 1).
    ``exclusion_px``: radius (surface px) around the best peak inside which the second-best peak is
    not looked for; it covers the main lobe, about 1 to 3 px wide for thin edges.
    ``min_template_edges``: fewer template edge pixels (inside the mask) is a featureless frame.
    """

    matcher: Matcher = "ncc"
    min_peak: float | None = None
    min_peak_ratio: float = 1.2
    exclusion_px: int = 5
    min_template_edges: int = 100

    def __post_init__(self) -> None:
        if self.matcher not in MATCHERS:
            raise ValueError(f"matcher must be one of {MATCHERS}, got {self.matcher!r}")
        if not 0.0 < self.peak_threshold <= 1.0:
            raise ValueError(f"min_peak must be in (0, 1], got {self.min_peak}")
        if not self.min_peak_ratio > 1.0:
            raise ValueError(f"min_peak_ratio must be > 1, got {self.min_peak_ratio}")
        if self.exclusion_px < 1 or self.min_template_edges < 1:
            raise ValueError(
                f"exclusion_px and min_template_edges must be >= 1, got {self.exclusion_px}, {self.min_template_edges}"
            )

    @property
    def peak_threshold(self) -> float:
        """The weak-peak threshold in use: ``min_peak``, or the matcher's default when it is None."""
        return _DEFAULT_MIN_PEAK[self.matcher] if self.min_peak is None else self.min_peak


def match(
    map_edges: np.ndarray,
    template_edges: np.ndarray,
    template_mask: np.ndarray | None,
    window: SearchWindow,
    predicted_col: float,
    predicted_row: float,
    config: MatchConfig,
    *,
    map_valid: np.ndarray | None = None,
) -> MatchResult:
    """Correlate the template inside ``window`` of the map and locate, grade and reject its peak.

    ``template_edges``: binary uint8 0/1, (h, w); ``map_edges``: binary uint8 (H, W), the WHOLE map
    (nonzero counts as 1 in both). ``template_mask`` (uint8 0/1 or None): 1 where the template holds
    real imagery (the orthorectified footprint is a rotated quad inside its bounding box; outside it
    must count neither as edge nor as non-edge); None means all of it.

    ``predicted_col``, ``predicted_row``: the predicted map position (px) of the template's top-left
    corner, only used for ``shift_px``.

    ``map_valid`` (uint8 0/1 (H, W) like ``map_edges``, or None for all valid): where the map holds
    real imagery (nodata, alpha or masked pixels are 0). Scores then use only the pixels valid in
    both the template mask and the map, and positions whose valid overlap is under
    :data:`MIN_VALID_OVERLAP` of the template's mask score 0 (see :func:`_score_surface`). A window
    wholly valid costs nothing more than no mask.

    Peak: the integer maximum of the score surface, refined by one Newton step on the quadratic
    through its 3 x 3 neighbourhood (central differences, gradient ``g`` and Hessian ``H`` with the
    cross term): ``offset = -H^-1 g``, clamped to +-0.5 px. A summit between 0.5 and 1 px away is a
    peak that straddles two pixels (with the cross term the step can pass 0.5 a little), so it is
    clamped; beyond 1 px the summit is not at this pixel at all (a ridge, not a peak): rejected.

    Covariance of an accepted match (px^2)::

        C = r / (r - 1) * [ (1 - p^2) / (n p) * (-H)^-1  +  I / 12 ]

    with ``p`` the peak score, ``n`` the template's edge pixels and ``r`` the peak ratio. The first
    term is the Laplace approximation of the matched filter: for a template equal to the map patch
    plus white noise with correlation ``p`` over ``n`` samples, the log-likelihood of the shift is
    ``n p / (1 - p^2)`` times the correlation surface, whose inverse negative Hessian is the term
    shown. It grows for a blurrier peak (smaller ``-H``) and a weaker one (smaller ``p``) and vanishes
    for a perfect one. It counts only edge pixels as samples, since the iid noise model overstates
    the information, yet for a large, clean frame it is still far below the second term, the
    variance of an error uniform over one pixel, which bounds the sub-pixel fit's accuracy on the
    cone-shaped peaks of thin edges and keeps ``C`` positive definite. The factor ``r / (r - 1)``
    inflates ``C`` when another position scores nearly as well (``1/r`` is the competitor's
    relative score); it is 1 for a unique peak. Errors of the orthorectification (attitude,
    altitude, terrain) are not included: they belong to whoever built the template.

    A rejected match carries no position information: its covariance is that of a position uniform
    over the window's top-left positions, ``diag(n_cols^2, n_rows^2) / 12`` with ``(n_rows, n_cols)``
    the surface's shape.

    Rejection (all reasons that apply are reported): fewer than ``min_template_edges`` template edges
    (the surface is then not computed, all zeros, and the position is the predicted one), peak on the
    surface border (the true position may lie outside the window), Hessian not negative definite
    ("flat surface"), sub-pixel step beyond 1 px, peak below ``config.peak_threshold``, peak ratio
    below ``min_peak_ratio``.
    """
    for image, name in (
        (map_edges, "map_edges"),
        (template_edges, "template_edges"),
        (template_mask, "template_mask"),
        (map_valid, "map_valid"),
    ):
        if image is not None and (image.dtype != np.uint8 or image.ndim != 2):
            raise ValueError(f"{name} must be a 2-D uint8 array, got {image.dtype} with shape {image.shape}")
    mask = np.ones(template_edges.shape, bool) if template_mask is None else template_mask != 0
    if mask.shape != template_edges.shape:
        raise ValueError(f"template_mask shape {mask.shape} differs from template shape {template_edges.shape}")
    if map_valid is not None and map_valid.shape != map_edges.shape:
        raise ValueError(f"map_valid shape {map_valid.shape} differs from map shape {map_edges.shape}")
    _check_window(window, template_edges.shape, map_edges.shape)
    template = (template_edges != 0) & mask
    n_edges = int(np.count_nonzero(template))
    surface_shape = (window.height - template.shape[0] + 1, window.width - template.shape[1] + 1)
    no_information = np.diag([surface_shape[1] ** 2 / 12.0, surface_shape[0] ** 2 / 12.0])
    if n_edges < config.min_template_edges:
        return MatchResult(
            col=float(predicted_col),
            row=float(predicted_row),
            shift_px=(0.0, 0.0),
            peak=0.0,
            peak_ratio=1.0,
            curvature=(0.0, 0.0),
            covariance_px2=no_information,
            accepted=False,
            reason=f"featureless frame ({n_edges} template edges < {config.min_template_edges})",
            surface=np.zeros(surface_shape, np.float32),
        )
    rows = slice(window.row0, window.row0 + window.height)
    cols = slice(window.col0, window.col0 + window.width)
    patch = map_edges[rows, cols] != 0
    valid = None if map_valid is None else map_valid[rows, cols] != 0
    if valid is not None and valid.all():
        valid = None  # the exact no-mask scores, without the extra transforms
    if valid is not None:
        patch &= valid
    surface = _score_surface(patch, template, mask, n_edges, config.matcher, valid)

    _, peak, _, (i_col, i_row) = cv2.minMaxLoc(surface)
    ratio = _peak_ratio(surface, i_col, i_row, peak, config.exclusion_px)
    reasons = []
    offset = np.zeros(2)
    curvature = (math.nan, math.nan)
    hessian = np.zeros((2, 2))
    if not (0 < i_col < surface_shape[1] - 1 and 0 < i_row < surface_shape[0] - 1):
        reasons.append("peak on the search border")
    else:
        gradient, hessian = _local_quadratic(surface, i_col, i_row)
        curvature = (float(-hessian[0, 0]), float(-hessian[1, 1]))
        if not (hessian[0, 0] < 0.0 and np.linalg.det(hessian) > 0.0):
            reasons.append(
                f"flat surface (curvature {curvature[0]:.3g}, {curvature[1]:.3g} /px^2; Hessian not negative definite)"
            )
        else:
            newton = np.linalg.solve(hessian, -gradient)
            offset = np.clip(newton, -0.5, 0.5)
            if np.any(np.abs(newton) > 1.0):
                reasons.append(f"ridge, not a peak (sub-pixel step {newton[0]:.2f}, {newton[1]:.2f} px)")
    if peak < config.peak_threshold:
        reasons.append(f"weak peak ({peak:.3g} < {config.peak_threshold:.3g})")
    if ratio < config.min_peak_ratio:
        reasons.append(f"ambiguous peak (ratio {ratio:.3g} < {config.min_peak_ratio:.3g})")

    accepted = not reasons
    col = window.col0 + i_col + float(offset[0])
    row = window.row0 + i_row + float(offset[1])
    return MatchResult(
        col=col,
        row=row,
        shift_px=(col - predicted_col, row - predicted_row),
        peak=float(peak),
        peak_ratio=ratio,
        curvature=curvature,
        covariance_px2=_covariance(hessian, peak, n_edges, ratio) if accepted else no_information,
        accepted=accepted,
        reason="; ".join(reasons),
        surface=surface,
    )


def _check_window(window: SearchWindow, template_shape: tuple[int, ...], map_shape: tuple[int, ...]) -> None:
    inside = (
        window.col0 >= 0
        and window.row0 >= 0
        and window.col0 + window.width <= map_shape[1]
        and window.row0 + window.height <= map_shape[0]
    )
    if not inside or window.height < template_shape[0] or window.width < template_shape[1]:
        raise ValueError(
            f"{window} must lie inside the map {map_shape} and hold the template {template_shape} (row, col)"
        )


def correlation_dft_shape(patch_shape: tuple[int, ...]) -> tuple[int, int]:
    """The (rows, cols) of the DFTs that correlate a template inside a map patch of ``patch_shape``
    (rows, cols): OpenCV's optimal sizes at or above the patch's."""
    return cv2.getOptimalDFTSize(patch_shape[0]), cv2.getOptimalDFTSize(patch_shape[1])


def _score_surface(
    patch: np.ndarray,
    template: np.ndarray,
    mask: np.ndarray,
    n_edges: int,
    matcher: Matcher,
    valid: np.ndarray | None = None,
) -> np.ndarray:
    """Score (float32) of every top-left position of the template inside the map patch (booleans).

    ``template`` is already False outside ``mask``. "ccorr": sum(T I) / n_edges. "ncc": Pearson's
    correlation of T and I over the mask, as ``TM_CCOEFF_NORMED`` with ``mask``; 0 where the map patch
    (or the template) is constant under the mask. With k = sum(M I) (= sum(M I^2), binary) and n the
    mask's pixels: r = (n sum(T I) - n_edges k) / sqrt(n_edges (n - n_edges) k (n - k)).

    ``valid`` (booleans, the patch's shape, or None for all valid): the map's valid pixels; ``patch``
    is already False outside it. Every sum then runs over the pixels valid in both the mask and the
    map, so at each position n = sum(M V) and n_edges = sum(T V) are correlations too (two more
    products and one more transform), "ccorr" is the fraction of the template edges on valid map that
    hit a map edge, and positions where n is below :data:`MIN_VALID_OVERLAP` of the mask score 0.
    """
    dft_shape = correlation_dft_shape(patch.shape)
    out_shape = (patch.shape[0] - template.shape[0] + 1, patch.shape[1] - template.shape[1] + 1)
    patch_spectrum = _spectrum(patch, dft_shape)
    template_spectrum = _spectrum(template, dft_shape)
    hits = _correlate(patch_spectrum, template_spectrum, out_shape)
    n_mask = float(np.count_nonzero(mask))
    if valid is None:
        if matcher == "ccorr":
            return hits / np.float32(n_edges)
        k = _correlate(patch_spectrum, _spectrum(mask, dft_shape), out_shape)
        return _pearson(hits, k, n_mask, n_edges)
    valid_spectrum = _spectrum(valid, dft_shape)
    mask_spectrum = _spectrum(mask, dft_shape)
    n = _correlate(valid_spectrum, mask_spectrum, out_shape)
    edges_on_valid = _correlate(valid_spectrum, template_spectrum, out_shape)
    enough = n >= MIN_VALID_OVERLAP * n_mask
    if matcher == "ccorr":
        fraction = np.zeros(out_shape, np.float32)
        np.divide(hits, edges_on_valid, out=fraction, where=enough & (edges_on_valid > 0.0))
        return fraction
    k = _correlate(patch_spectrum, mask_spectrum, out_shape)
    return np.where(enough, _pearson(hits, k, n, edges_on_valid), np.float32(0.0))


def _pearson(hits: np.ndarray, k: np.ndarray, n: float | np.ndarray, n_edges: float | np.ndarray) -> np.ndarray:
    """Pearson's r (float32) of binary T and I from the counts sum(T I), sum(M I), sum(M), sum(T);
    0 where either image is constant (formula in :func:`_score_surface`)."""
    variance = k * (n - k)  # exactly 0 where k is 0 or n: both factors are exact integers
    variance *= n_edges * (n - n_edges)
    coefficient = np.zeros(hits.shape, np.float32)
    np.divide(n * hits - n_edges * k, np.sqrt(variance), out=coefficient, where=variance > 0.0)
    return coefficient


def _spectrum(image: np.ndarray, dft_shape: tuple[int, ...]) -> np.ndarray:
    """Packed real DFT (CCS) of a boolean image zero-padded to dft_shape."""
    padded = np.zeros(dft_shape, np.float32)
    padded[: image.shape[0], : image.shape[1]] = image
    return cv2.dft(padded, nonzeroRows=image.shape[0])


def _correlate(patch_spectrum: np.ndarray, kernel_spectrum: np.ndarray, out_shape: tuple[int, int]) -> np.ndarray:
    """``c[i, j] = sum_xy kernel[y, x] * patch[i + y, j + x]`` for every valid (i, j): exact counts, float32.

    Both arguments are :func:`_spectrum` of boolean images padded to the same size. Circular
    correlation through the DFT; no wrap-around reaches the valid positions because the padded size
    is at least the patch's. Inputs are binary, so ``c`` is an integer (exact in float32 below
    2^24): rounding removes the transforms' round-off (below 0.1 even for half-full 1300 x 1500
    patches).
    """
    product = cv2.mulSpectrums(patch_spectrum, kernel_spectrum, 0, conjB=True)
    full = cv2.idft(product, flags=cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE, nonzeroRows=out_shape[0])
    return np.rint(full[: out_shape[0], : out_shape[1]])


def _peak_ratio(surface: np.ndarray, i_col: int, i_row: int, peak: float, exclusion_px: int) -> float:
    """Best peak / highest other local maximum (3 x 3) outside a disk of radius exclusion_px around it.

    inf if there is no such maximum or it is <= 0.
    """
    candidates = (surface >= cv2.dilate(surface, _NEIGHBOURS)).view(np.uint8)
    cv2.circle(candidates, (i_col, i_row), exclusion_px, 0, thickness=-1)
    if cv2.countNonZero(candidates) == 0:
        return math.inf
    second = cv2.minMaxLoc(surface, mask=candidates)[1]
    return peak / second if second > 0.0 else math.inf


def _local_quadratic(surface: np.ndarray, i_col: int, i_row: int) -> tuple[np.ndarray, np.ndarray]:
    """Gradient (2,) and Hessian (2, 2), in (col, row), of the surface at an interior pixel.

    Central differences on the 3 x 3 neighbourhood, the cross term from the four diagonal pixels.
    """
    z = surface[i_row - 1 : i_row + 2, i_col - 1 : i_col + 2].astype(np.float64)
    gradient = np.array([z[1, 2] - z[1, 0], z[2, 1] - z[0, 1]]) / 2.0
    h_cc = z[1, 2] - 2.0 * z[1, 1] + z[1, 0]
    h_rr = z[2, 1] - 2.0 * z[1, 1] + z[0, 1]
    h_cr = (z[2, 2] - z[2, 0] - z[0, 2] + z[0, 0]) / 4.0
    return gradient, np.array([[h_cc, h_cr], [h_cr, h_rr]])


def _covariance(hessian: np.ndarray, peak: float, n_edges: int, ratio: float) -> np.ndarray:
    """The accepted match's covariance (px^2); formula and rationale in :func:`match`."""
    fit = max(0.0, 1.0 - peak**2) / (n_edges * peak) * np.linalg.inv(-hessian)
    inflation = 1.0 if math.isinf(ratio) else ratio / (ratio - 1.0)
    return inflation * (fit + _PIXEL_VAR_PX2 * np.eye(2))
