"""The edge-detector interface and the registry every detector is entered in.

A detector turns a gray image (H, W) uint8, with an optional validity mask, into a binary
edge image (H, W) uint8 in {0, 1}. Window detectors (the SVR family) binarise with Otsu and
classify every 3x3 window; they are applied through their 512-entry truth table, evaluated
64 pixels at a time on the packed image (:mod:`harness.vision.bitplanes`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from harness.errors import HarnessError
from harness.vision.bitplanes import apply_truth_table_above, apply_truth_table_packed
from harness.vision.preprocess import binarise, otsu_threshold
from harness.vision.svr import SvrModel, load_model
from harness.vision.windows import all_patterns, classify_directly

MASK_RIM_PX = 3  # Canny's 5x5 Gaussian plus its 3x3 gradient reach 3 px

__all__ = [
    "inner_mask",
    "restrict_to_mask",
    "EdgeDetector",
    "WindowDetector",
    "DetectorSpec",
    "register",
    "make_detector",
    "detector_names",
]


class EdgeDetector(Protocol):
    """Anything that segments a gray image into edges."""

    name: str

    def detect(self, gray: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Binary edges (H, W) uint8 of ``gray``; 0 wherever ``mask`` (uint8/bool) is 0."""
        ...

    def segment_map(self, gray: np.ndarray, block_px: int, mask: np.ndarray | None = None) -> np.ndarray:
        """Binary edges of a whole map; thresholds may follow blocks of ``block_px`` (a footprint across).

        ``mask`` (uint8/bool, nonzero valid): the map's valid pixels; as in :meth:`detect`, the
        thresholds come from the valid pixels less their rim and the edges are 0 outside them.
        """
        ...


def inner_mask(mask: np.ndarray) -> np.ndarray:
    """The mask less its rim (``MASK_RIM_PX`` wide), uint8 0/1.

    The rim is where a window, a smoothing kernel or a gradient straddles valid and invalid
    pixels: an artefact, not an edge of the scene. The same rim applies to every detector, so
    none gains from it; thresholds are computed inside it too.
    """
    size = 2 * MASK_RIM_PX + 1
    return cv2.erode(mask.astype(np.uint8), np.ones((size, size), np.uint8), borderType=cv2.BORDER_CONSTANT)


def restrict_to_mask(edges: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """Edges with everything outside the inner mask set to 0 (unchanged without a mask)."""
    if mask is None:
        return edges
    return edges * inner_mask(mask)


@dataclass
class WindowDetector:
    """Otsu binarisation, then a 3x3 window classifier applied through its truth table."""

    name: str
    classify: Callable[[np.ndarray], np.ndarray]  # binary windows (N, 9) -> (N,) {0, 1}
    # match each frame's grey levels to the map's under its footprint before Otsu
    # (harness.vision.radiometry); the AVL pipeline reads this flag
    match_map_histogram: bool = False

    def __post_init__(self) -> None:
        self.truth_table = np.asarray(self.classify(all_patterns()), dtype=np.uint8)

    def detect(self, gray: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Edges: the truth table evaluated bit-parallel on the image packed above its Otsu level."""
        level = otsu_threshold(gray, None if mask is None else inner_mask(mask))
        return restrict_to_mask(apply_truth_table_above(gray, level, self.truth_table), mask)

    def segment_map(self, gray: np.ndarray, block_px: int, mask: np.ndarray | None = None) -> np.ndarray:
        """Edges of a whole map, binarised with Otsu levels local to ``block_px`` blocks (of the
        pixels inside the inner ``mask``), 0 outside the inner mask."""
        level_mask = None if mask is None else inner_mask(mask)
        binary = binarise(gray, level_mask, block_px=block_px)
        return restrict_to_mask(apply_truth_table_packed(binary, self.truth_table), mask)

    def detect_directly(self, gray: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Edges by evaluating the classifier on every window (slow reference path)."""
        level_mask = None if mask is None else inner_mask(mask)
        return restrict_to_mask(classify_directly(binarise(gray, level_mask), self.classify), mask)


@dataclass(frozen=True)
class DetectorSpec:
    """A registry entry: the name used in scenarios and tables, a one-line description, a factory."""

    name: str
    description: str
    factory: Callable[[SvrModel], EdgeDetector]  # the SVR model the svr-* and rtl-* detectors use


_REGISTRY: dict[str, DetectorSpec] = {}


def register(spec: DetectorSpec) -> DetectorSpec:
    """Enter a detector in the registry (names are unique)."""
    if spec.name in _REGISTRY:
        raise ValueError(f"edge detector {spec.name!r} registered twice")
    _REGISTRY[spec.name] = spec
    return spec


def detector_names() -> list[str]:
    """Registered detector names, in registration order."""
    return list(_REGISTRY)


def detector_specs() -> list[DetectorSpec]:
    """Registered detector specs, in registration order."""
    return list(_REGISTRY.values())


def make_detector(name: str, model: SvrModel | None = None) -> EdgeDetector:
    """A new detector by registry name, the SVR ones with ``model`` (default: the shipped model);
    an unknown name lists the known ones."""
    try:
        spec = _REGISTRY[name]
    except KeyError:
        raise HarnessError(f"unknown edge detector {name!r}; known: {', '.join(_REGISTRY)}") from None
    return spec.factory(model if model is not None else load_model())
