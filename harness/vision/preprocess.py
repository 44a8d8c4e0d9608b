"""Pre-processing as in the paper: RGB -> gray with its weights, then Otsu binarisation."""

from __future__ import annotations

import cv2
import numba
import numpy as np

__all__ = [
    "GRAY_WEIGHTS",
    "MIN_VALID_FRACTION",
    "to_gray",
    "gray_histogram",
    "otsu_level",
    "otsu_threshold",
    "binarise",
    "local_otsu_levels",
]

GRAY_WEIGHTS = (0.2989, 0.5870, 0.1140)  # R, G, B (the paper's step 1)
MIN_VALID_FRACTION = 0.25  # a local Otsu square with fewer valid pixels than this has no level of its own


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """Gray uint8 (H, W) of an RGB uint8 image (H, W, 3): 0.2989 R + 0.5870 G + 0.1140 B, rounded."""
    if rgb.ndim == 2:
        return rgb
    r, g, b = GRAY_WEIGHTS
    gray = cv2.transform(rgb, np.array([[r, g, b]], dtype=np.float32))
    return np.asarray(gray).reshape(rgb.shape[:2])


@numba.njit(cache=True, boundscheck=False)
def _histogram(words: np.ndarray, tail: np.ndarray) -> np.ndarray:
    # eight sub-histograms, one per byte of a word, so that equal neighbours do not wait on one counter
    counts = np.zeros(8 * 256, np.int32)
    byte = np.uint64(0xFF)
    for i in range(words.size):
        x = words[i]
        counts[np.intp(x & byte)] += 1
        counts[256 + np.intp((x >> np.uint64(8)) & byte)] += 1
        counts[512 + np.intp((x >> np.uint64(16)) & byte)] += 1
        counts[768 + np.intp((x >> np.uint64(24)) & byte)] += 1
        counts[1024 + np.intp((x >> np.uint64(32)) & byte)] += 1
        counts[1280 + np.intp((x >> np.uint64(40)) & byte)] += 1
        counts[1536 + np.intp((x >> np.uint64(48)) & byte)] += 1
        counts[1792 + np.intp(x >> np.uint64(56))] += 1
    for v in tail:
        counts[v] += 1
    return counts.reshape(8, 256).sum(axis=0).astype(np.int64)


def gray_histogram(gray: np.ndarray) -> np.ndarray:
    """Counts (256,) int64 of each uint8 gray level in ``gray`` (any shape)."""
    if gray.dtype != np.uint8:
        raise ValueError(f"a gray histogram takes uint8 pixels, got {gray.dtype}")
    flat = np.ascontiguousarray(gray).reshape(-1)
    whole = flat.size - flat.size % 8
    return _histogram(flat[:whole].view(np.uint64), flat[whole:])


@numba.njit(cache=True)
def otsu_level(counts: np.ndarray) -> int:
    """Otsu's threshold of a 256-level histogram: the last dark level t (binarise with gray > t)
    maximising the between-class variance; the first strict maximum, 0 when no split has two
    classes. The same arithmetic, in the same order, as OpenCV's ``THRESH_OTSU`` on 8-bit images
    (``getThreshVal_Otsu_8u``), so the two give the same level."""
    scale = 1.0 / counts.sum()
    mu = 0.0
    for i in range(256):
        mu += i * np.float64(counts[i])
    mu *= scale
    mu1 = 0.0
    q1 = 0.0
    max_sigma = 0.0
    max_val = 0
    eps = np.float64(np.finfo(np.float32).eps)
    for i in range(256):
        p_i = counts[i] * scale
        mu1 *= q1
        q1 += p_i
        q2 = 1.0 - q1
        if min(q1, q2) < eps or max(q1, q2) > 1.0 - eps:
            continue
        mu1 = (mu1 + i * p_i) / q1
        mu2 = (mu - q1 * mu1) / q2
        sigma = q1 * q2 * (mu1 - mu2) * (mu1 - mu2)
        if sigma > max_sigma:
            max_sigma = sigma
            max_val = i
    return max_val


def otsu_threshold(gray: np.ndarray, mask: np.ndarray | None = None) -> int:
    """Otsu's threshold (the level minimising within-class variance) of the uint8 gray pixels (under
    ``mask``), as OpenCV's ``THRESH_OTSU`` gives it (:func:`otsu_level`). 0 when the mask holds no pixel.
    """
    values = gray if mask is None else gray[mask.astype(bool)]
    if values.size == 0:
        return 0
    return int(otsu_level(gray_histogram(values)))


def local_otsu_levels(gray: np.ndarray, block_px: int, mask: np.ndarray | None = None) -> np.ndarray:
    """Otsu's level per pixel (H, W) float32, local to ``block_px``-wide squares.

    Levels are computed on squares ``block_px`` wide centred every ``block_px / 4`` pixels
    (clipped to the image) and bilinearly interpolated between those centres. A large map
    binarised with one global level splits its regions differently from a camera frame
    binarised with the frame's own level; with ``block_px`` about a camera footprint, the
    level at the middle of a footprint is close to the level of the footprint itself.

    With ``mask`` (uint8/bool (H, W), nonzero valid) each square's level is computed from its
    valid pixels only; a square with fewer than :data:`MIN_VALID_FRACTION` of its pixels valid has
    no level, and the interpolation weighs the squares that have one (normalised convolution).
    Where no nearby square has a level, the level of all valid pixels is used.
    """
    h, w = gray.shape
    stride = max(1, block_px // 4)
    half = block_px // 2
    r_centres = _centres(h, stride)
    c_centres = _centres(w, stride)
    squares = [
        [(slice(max(0, r - half), r + half + 1), slice(max(0, c - half), c + half + 1)) for c in c_centres]
        for r in r_centres
    ]
    rows_weights = _hat_weights(r_centres.astype(float), h)
    cols_weights = _hat_weights(c_centres.astype(float), w)
    if mask is None:
        levels = np.array([[otsu_threshold(gray[sq]) for sq in row] for row in squares], dtype=np.float32)
        # separable linear interpolation between the centres: out = R^T @ levels @ C
        return np.asarray(rows_weights.T @ levels @ cols_weights, dtype=np.float32)
    valid = mask.astype(bool)
    levels = np.zeros((len(r_centres), len(c_centres)), np.float32)
    known = np.zeros_like(levels)
    for i, row in enumerate(squares):
        for j, sq in enumerate(row):
            square_valid = valid[sq]
            if np.count_nonzero(square_valid) >= MIN_VALID_FRACTION * square_valid.size:
                levels[i, j] = otsu_threshold(gray[sq], square_valid)
                known[i, j] = 1.0
    weighted = rows_weights.T @ (levels * known) @ cols_weights
    weight = rows_weights.T @ known @ cols_weights
    fallback = np.float32(otsu_threshold(gray, valid))
    out = np.full((h, w), fallback, np.float32)
    np.divide(weighted, weight, out=out, where=weight > 1e-6)
    return out


def _centres(n: int, stride: int) -> np.ndarray:
    """Centres every ``stride`` pixels covering 0..n-1, symmetric about the middle."""
    count = max(1, round((n - 1) / stride) + 1)
    return np.round(np.linspace(0, n - 1, count)).astype(int)


def _hat_weights(centres: np.ndarray, n: int) -> np.ndarray:
    """(len(centres), n) weights of linear interpolation from the centres onto pixels 0..n-1."""
    eye = np.eye(len(centres), dtype=np.float32)
    return np.stack([np.interp(np.arange(n), centres, row) for row in eye]).astype(np.float32)


def binarise(gray: np.ndarray, mask: np.ndarray | None = None, block_px: int | None = None) -> np.ndarray:
    """Binary image (H, W) uint8 in {0, 1}: 1 where gray > Otsu's threshold.

    The threshold is computed from the pixels under ``mask`` (nonzero valid) only; with
    ``block_px`` it is local (see :func:`local_otsu_levels`). Pixels outside the mask are
    thresholded too: callers discard them (and the rim next to them) afterwards.
    """
    if block_px is None:
        return (gray > otsu_threshold(gray, mask)).astype(np.uint8)
    return (gray > local_otsu_levels(gray, block_px, mask)).astype(np.uint8)
