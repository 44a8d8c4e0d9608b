"""The per-frame absolute visual localisation (AVL) pipeline.

For each camera frame: orthorectify it onto the matching grid (north up: the reference map's
pixel grid, decimated by an integer factor to about the camera's ground resolution) using the
ESTIMATED pose; convert to gray with the paper's weights;
segment with the chosen edge detector (Otsu + SVR windows, or a baseline); correlate with the
map segmented by the same detector inside a search window sized from the predicted position
uncertainty; turn the correlation peak into a position fix with a covariance.

Why decimate: a map sharper than the camera shows texture edges (crop rows, grain) the camera
cannot resolve; segmenting both at the camera's resolution compares like with like. With a
factor of 1 the grid is the map's own.

Frames: the fix is the aircraft's horizontal position, as WGS-84 (lat, lon) in radians and as
reference-map CRS coordinates; its covariance is in metres^2 on the map grid's (east, north) axes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from harness.flight.trajectory import TrajectoryPoint
from harness.geo.frames import EnuFrame
from harness.geo.tile import MapTile
from harness.sensors.camera import CameraFrame, CameraModel, rotation_body_to_ned
from harness.vision.edges import EdgeDetector
from harness.vision.matching import MatchConfig, correlation_dft_shape, match, search_window
from harness.vision.preprocess import to_gray
from harness.vision.radiometry import match_histogram

__all__ = [
    "MatchingGrid",
    "MapEdges",
    "MAX_MASKED_FRACTION",
    "MAX_EDGE_RAYS",
    "grid_validity",
    "frame_validity",
    "masked_footprint_reason",
    "AvlConfig",
    "AvlFix",
    "AvlPipeline",
    "orthorectify",
    "decimate",
    "matching_decimation",
]

_GRID_STEPS = 5
MAX_EDGE_RAYS = 256  # edge pixels (evenly spaced in raster order) a fix keeps as its rays
_MAX_TEMPLATE_PX = 4096  # a footprint larger than this (very oblique view) is not matched
_WHOLE_CELL = 0.999  # a decimated validity at least this is a wholly valid grid cell (area-average round-off)
MAX_MASKED_FRACTION = 0.5  # a footprint more masked than this (frame or map) gives no fix


def decimate(map_gray: np.ndarray, factor: int) -> np.ndarray:
    """The map averaged down by an integer ``factor`` (area averaging); unchanged for 1.

    Grid pixel ``(c, r)`` is the mean of map pixels ``k c .. k c + k - 1`` exactly: the map is cut to
    whole multiples of ``k`` first (resizing 8192 px to 2730 would average cells 3.0007 px wide and
    drift by a map pixel towards the tile's centre).
    """
    if factor == 1:
        return map_gray
    h, w = map_gray.shape[:2]
    whole = map_gray[: h - h % factor, : w - w % factor]
    return cv2.resize(whole, (w // factor, h // factor), interpolation=cv2.INTER_AREA)


def matching_decimation(camera_gsd_m: float, map_gsd_m: float) -> int:
    """Integer factor that brings the map's GSD closest to the camera's (at least 1)."""
    return max(1, round(camera_gsd_m / map_gsd_m))


_GRAY_STRIP_ROWS = 512


def _tile_gray(tile: MapTile) -> np.ndarray:
    """The whole tile in gray (uint8 (H, W), :func:`to_gray`), converted in strips of rows: a whole
    RGB copy of an 8192-pixel tile would add 192 MiB to the run's peak memory for a moment."""
    gray = np.empty((tile.height, tile.width), np.uint8)
    for row0 in range(0, tile.height, _GRAY_STRIP_ROWS):
        rows = min(_GRAY_STRIP_ROWS, tile.height - row0)
        gray[row0 : row0 + rows] = to_gray(tile.read_window(0, row0, tile.width, rows))
    return gray


@dataclass(frozen=True)
class MatchingGrid:
    """The reference map in gray on the matching grid, ready to be segmented by each detector.

    ``valid``: uint8 0/1 on the grid, 1 where the whole grid cell is valid imagery (no nodata,
    alpha-transparent or masked map pixel contributes to it); None when every map pixel is valid.
    """

    gray: np.ndarray
    decimation: int
    footprint_px: int  # about one camera footprint across, in grid pixels
    valid: np.ndarray | None = None

    @classmethod
    def for_camera(cls, tile: MapTile, camera: CameraModel, height_m: float) -> MatchingGrid:
        """Decimate the tile to about the camera's nadir GSD at ``height_m`` (metres above ground)."""
        decimation = matching_decimation(camera.nadir_gsd_m(height_m), tile.gsd_m)
        width_m, height_px_m = camera.nadir_footprint_m(height_m)
        footprint_px = round(math.sqrt(width_m * height_px_m) / (tile.gsd_m * decimation))
        gray = decimate(_tile_gray(tile), decimation)
        valid = grid_validity(tile.read_all_valid(), decimation) if tile.has_mask else None
        return cls(gray, decimation, footprint_px, valid)

    def segment(self, detector: EdgeDetector) -> MapEdges:
        """The map segmented by ``detector`` on this grid."""
        return MapEdges.segment(self.gray, detector, self.decimation, self.footprint_px, self.valid)


@dataclass
class MapEdges:
    """The reference map segmented once by one detector, on the matching grid (binary uint8).

    Grid pixel ``(c, r)`` covers map pixels ``k c .. k c + k - 1`` (k = ``decimation``).
    ``valid``: the grid's validity (uint8 0/1, see :class:`MatchingGrid`) or None (all valid); the
    edges are 0 outside it and within :data:`~harness.vision.edges.base.MASK_RIM_PX` of it.
    """

    detector: str
    edges: np.ndarray
    decimation: int
    seconds: float
    valid: np.ndarray | None = None
    gray: np.ndarray | None = None  # the grid's gray (shared, not copied), for radiometric normalisation

    @classmethod
    def segment(
        cls,
        grid_gray: np.ndarray,
        detector: EdgeDetector,
        decimation: int = 1,
        footprint_px: int = 1024,
        valid: np.ndarray | None = None,
    ) -> MapEdges:
        """Segment the whole map, already decimated to the matching grid (gray (H, W) uint8).

        ``footprint_px``: about a camera footprint on the grid; binarising detectors take Otsu
        levels local to blocks this wide, so map and frame are split by comparable thresholds.
        ``valid`` (uint8 0/1 (H, W) or None): the grid's valid pixels; thresholds come from them
        only and edges are 0 outside them and on their rim, as for a frame's footprint.
        """
        start = time.perf_counter()
        edges = detector.segment_map(grid_gray, footprint_px, valid)
        return cls(detector.name, edges, decimation, time.perf_counter() - start, valid, grid_gray)


def grid_validity(valid: np.ndarray, factor: int) -> np.ndarray:
    """Validity uint8 0/1 on the grid decimated by ``factor`` (as :func:`decimate` does) of a map's
    validity (H, W) in [0, 1]: 1 only where every map pixel of the grid cell is valid."""
    return (decimate(valid.astype(np.float32), factor) >= _WHOLE_CELL).astype(np.uint8)


def frame_validity(
    footprint: np.ndarray,
    frame_mask: np.ndarray | None,
    model: CameraModel,
    pose: TrajectoryPoint,
    tile: MapTile,
    enu: EnuFrame,
    decimation: int = 1,
) -> np.ndarray:
    """Validity uint8 0/1 of an orthorectified frame on the matching grid: its ``footprint`` (the
    mask :func:`orthorectify` returns) AND the camera's own ``frame_mask`` (uint8 (H, W) in image
    pixels, 1 valid; None when all valid) warped the same way.

    The frame mask goes through :func:`orthorectify` like the image (bilinear) and is kept where it
    is at least one half: nearest-neighbour warping but for ties on the mask's border.
    """
    if frame_mask is None:
        return footprint
    rectified = orthorectify(frame_mask.astype(np.uint8) * 255, model, pose, tile, enu, decimation)
    if rectified is None:
        raise ValueError("the frame mask cannot be orthorectified where its frame was")
    return footprint & (rectified[0] >= 128).astype(np.uint8)


def masked_footprint_reason(
    footprint: np.ndarray, validity: np.ndarray, map_valid: np.ndarray | None, col0: int, row0: int
) -> str | None:
    """The no-fix reason of a frame whose footprint is mostly masked, or None.

    ``footprint``: the orthorectified footprint (uint8 0/1, template grid); ``validity``: the
    frame's validity on the same grid (:func:`frame_validity`); ``map_valid``: the grid's validity
    (:attr:`MapEdges.valid`, None when all valid), looked up under the predicted footprint whose
    top-left grid pixel is (``col0``, ``row0``). A footprint pixel is invalid when masked in the
    frame or on the map; footprint pixels off the map are not counted (the search handles them).
    Reason when more than :data:`MAX_MASKED_FRACTION` of the counted pixels are invalid:
    ``"footprint mostly masked (xx % invalid)"``.
    """
    usable = validity.astype(bool)
    counted = footprint.astype(bool)
    if map_valid is not None:
        on_map = np.zeros(footprint.shape, bool)
        valid_under = np.zeros(footprint.shape, bool)
        r0, c0 = max(row0, 0), max(col0, 0)
        r1 = min(row0 + footprint.shape[0], map_valid.shape[0])
        c1 = min(col0 + footprint.shape[1], map_valid.shape[1])
        if r1 > r0 and c1 > c0:
            inner = (slice(r0 - row0, r1 - row0), slice(c0 - col0, c1 - col0))
            on_map[inner] = True
            valid_under[inner] = map_valid[r0:r1, c0:c1] != 0
        counted &= on_map
        usable &= valid_under
    n = np.count_nonzero(counted)
    if n == 0:
        return None
    invalid = 1.0 - np.count_nonzero(usable & counted) / n
    if invalid <= MAX_MASKED_FRACTION:
        return None
    return f"footprint mostly masked ({100.0 * invalid:.0f} % invalid)"


@dataclass(frozen=True)
class AvlConfig:
    """Fix quality and covariance settings."""

    match: MatchConfig = field(default_factory=MatchConfig)
    n_sigma: float = 3.0  # search half-size, in predicted-position standard deviations
    min_sigma_m: float = 5.0  # floor of the predicted position uncertainty used for the search
    # Attitude uncertainty projected to the ground, (h sigma_tilt)^2. 0 when a filter consumes the fix:
    # it models the attitude error in the fix's Jacobian instead.
    tilt_sigma_rad: float = 0.005
    map_sigma_m: float = 1.0  # georeferencing error of the map relative to the imagery seen (1 sigma, m)


@dataclass(frozen=True)
class AvlFix:
    """The outcome of one frame; position fields are NaN when the frame produced no fix."""

    index: int
    t_capture_s: float
    accepted: bool
    reason: str
    lat_rad: float
    lon_rad: float
    x_m: float  # reference-map CRS
    y_m: float
    covariance_m2: np.ndarray  # (2, 2), east/north on the map grid
    peak: float
    peak_ratio: float
    curvature: tuple[float, float]
    latency_s: float  # measured wall time of the whole per-frame pipeline
    stage_s: dict[str, float]
    surface: np.ndarray | None = None
    template_edges: np.ndarray | None = None
    # Unit rays (K, 3), body axes, through the template's edge pixels as the fix's estimated pose saw
    # them: the ground the matcher aligned, for the fix's attitude and height Jacobian (None: no fix).
    edge_rays_body: np.ndarray | None = None
    template_px: int = 0  # pixels of the orthorectified template (0: the frame was not warped)
    dft_points: int = 0  # points of each DFT that correlated it with the map (0: no correlation)

    def rays_body(self, camera_rays_body: np.ndarray) -> np.ndarray:
        """The unit rays (K, 3), body axes, the fix's position rests on: its edge rays, or
        ``camera_rays_body`` (rays chosen for the camera, e.g. its footprint's) when it has none."""
        return camera_rays_body if self.edge_rays_body is None else self.edge_rays_body


def orthorectify(
    image: np.ndarray,
    model: CameraModel,
    pose: TrajectoryPoint,
    tile: MapTile,
    enu: EnuFrame,
    decimation: int = 1,
) -> tuple[np.ndarray, np.ndarray, tuple[int, int]] | None:
    """Warp a frame onto the tile's pixel grid decimated by ``decimation``, as seen from ``pose``.

    The camera is calibrated: the raw frame is first undistorted with the model's lens (a cached
    remap onto the pinhole image of the same K), which the ground homography then maps.
    Returns (north-up image, validity mask uint8 0/1, (col0, row0) of its top-left grid pixel),
    or None when the view reaches the horizon or its footprint is implausibly large.
    """
    grid = model.grid_px(_GRID_STEPS)
    camera_enu = enu.from_geodetic(np.array(pose.lat_rad), np.array(pose.lon_rad), np.array(pose.alt_m))
    ground_up = float(enu.from_geodetic(np.array(pose.lat_rad), np.array(pose.lon_rad), np.array(0.0))[..., 2])
    ground = model.ground_points(grid, camera_enu.reshape(3), pose.rpy_rad, ground_up, raw=False)
    if not np.all(np.isfinite(ground)):
        return None
    lat, lon, _ = enu.to_geodetic(ground)
    col, row = tile.latlon_to_pixel(lat, lon)
    col, row = (col + 0.5) / decimation - 0.5, (row + 0.5) / decimation - 0.5
    lo = np.floor([col.min(), row.min()]).astype(int)
    hi = np.ceil([col.max(), row.max()]).astype(int)
    size = hi - lo + 1
    if np.any(size > _MAX_TEMPLATE_PX):
        return None
    image_to_tile, _ = cv2.findHomography(grid, np.column_stack([col, row]))
    to_template = np.array([[1.0, 0.0, -lo[0]], [0.0, 1.0, -lo[1]], [0.0, 0.0, 1.0]]) @ image_to_tile
    dsize = (int(size[0]), int(size[1]))
    warped = cv2.warpPerspective(model.undistort(image), to_template, dsize, flags=cv2.INTER_LINEAR, borderValue=0)
    seen = model.undistorted_valid()
    mask = cv2.warpPerspective(seen, to_template, dsize, flags=cv2.INTER_NEAREST, borderValue=0)
    return warped, mask, (int(lo[0]), int(lo[1]))


class AvlPipeline:
    """Frames -> fixes with one detector and one matcher, against one segmented reference map."""

    def __init__(
        self,
        detector: EdgeDetector,
        map_edges: MapEdges,
        tile: MapTile,
        enu: EnuFrame,
        camera: CameraModel,
        config: AvlConfig | None = None,
    ) -> None:
        if map_edges.detector != detector.name:
            raise ValueError(f"map segmented by {map_edges.detector!r}, frames by {detector.name!r}")
        self.detector = detector
        self.map_edges = map_edges
        self.tile = tile
        self.enu = enu
        self.camera = camera
        self.config = config or AvlConfig()

    def skip(self, frame: CameraFrame, reason: str) -> AvlFix:
        """The outcome of a frame that is not processed at all, for ``reason``."""
        return self._no_fix(frame, reason, time.perf_counter(), {})

    def _no_fix(
        self, frame: CameraFrame, reason: str, started: float, stage: dict[str, float], template_px: int = 0
    ) -> AvlFix:
        nan = float("nan")
        return AvlFix(
            frame.index,
            frame.t_s,
            False,
            reason,
            nan,
            nan,
            nan,
            nan,
            np.full((2, 2), np.nan),
            nan,
            nan,
            (nan, nan),
            time.perf_counter() - started,
            stage,
            template_px=template_px,
        )

    def _matched_to_map(self, gray: np.ndarray, mask: np.ndarray, col0: int, row0: int) -> np.ndarray:
        """The frame's gray with the grey-level distribution of the map under its predicted footprint
        (template pixel (0, 0) at grid (col0, row0); pixels off the map or masked do not count)."""
        grid = self.map_edges.gray
        if grid is None:
            raise ValueError(f"{self.detector.name} needs the map's gray: segment the map through MatchingGrid")
        h, w = gray.shape
        r0, c0 = max(row0, 0), max(col0, 0)
        r1, c1 = min(row0 + h, grid.shape[0]), min(col0 + w, grid.shape[1])
        if r1 <= r0 or c1 <= c0:
            return gray
        reference = grid[r0:r1, c0:c1]
        under = mask[r0 - row0 : r1 - row0, c0 - col0 : c1 - col0]
        valid = under if self.map_edges.valid is None else under & self.map_edges.valid[r0:r1, c0:c1]
        return match_histogram(gray, reference, mask, valid)

    def process(
        self, frame: CameraFrame, estimate: TrajectoryPoint, sigma_m: float, keep_arrays: bool = False
    ) -> AvlFix:
        """The fix from one frame, given the estimated pose at its capture time and the predicted
        horizontal position standard deviation ``sigma_m`` (metres).

        ``keep_arrays`` keeps the correlation surface and template edges for logging.
        """
        started = time.perf_counter()
        stage: dict[str, float] = {}
        if not frame.valid or frame.image is None:
            return self._no_fix(frame, f"no image: {frame.reason}", started, stage)

        t = time.perf_counter()
        rectified = orthorectify(frame.image, self.camera, estimate, self.tile, self.enu, self.map_edges.decimation)
        stage["orthorectify"] = time.perf_counter() - t
        if rectified is None:
            return self._no_fix(frame, "view too oblique to orthorectify", started, stage)
        warped, footprint, (col0, row0) = rectified
        template_px = warped.shape[0] * warped.shape[1]
        mask = frame_validity(
            footprint, frame.mask, self.camera, estimate, self.tile, self.enu, self.map_edges.decimation
        )
        masked = masked_footprint_reason(footprint, mask, self.map_edges.valid, col0, row0)
        if masked is not None:
            return self._no_fix(frame, masked, started, stage, template_px)

        t = time.perf_counter()
        gray = to_gray(warped)
        if getattr(self.detector, "match_map_histogram", False):
            gray = self._matched_to_map(gray, mask, col0, row0)
        stage["gray"] = time.perf_counter() - t
        t = time.perf_counter()
        template = self.detector.detect(gray, mask)
        stage["edges"] = time.perf_counter() - t

        t = time.perf_counter()
        gsd = self.tile.gsd_m * self.map_edges.decimation
        sigma_px = max(sigma_m, self.config.min_sigma_m) / gsd
        window = search_window(
            col0, row0, template.shape, sigma_px, self.map_edges.edges.shape, n_sigma=self.config.n_sigma
        )
        if window is None:
            stage["correlate"] = time.perf_counter() - t
            return self._no_fix(frame, "search window outside the map", started, stage, template_px)
        result = match(
            self.map_edges.edges, template, mask, window, col0, row0, self.config.match, map_valid=self.map_edges.valid
        )
        stage["correlate"] = time.perf_counter() - t

        # The aircraft sits where the estimate put it, moved by the shift that aligned the views.
        est_col, est_row = self.tile.latlon_to_pixel(np.array(estimate.lat_rad), np.array(estimate.lon_rad))
        k = self.map_edges.decimation
        fix_col, fix_row = float(est_col) + k * result.shift_px[0], float(est_row) + k * result.shift_px[1]
        x, y = self.tile.pixel_to_crs(np.array(fix_col), np.array(fix_row))
        lat, lon = self.tile.pixel_to_latlon(np.array(fix_col), np.array(fix_row))
        flip = np.diag([1.0, -1.0])  # rows grow southwards, northings northwards
        cov = flip @ result.covariance_px2 @ flip * gsd**2
        cov = cov + np.eye(2) * ((estimate.alt_m * self.config.tilt_sigma_rad) ** 2 + self.config.map_sigma_m**2)
        return AvlFix(
            frame.index,
            frame.t_s,
            result.accepted,
            result.reason,
            float(lat),
            float(lon),
            float(x),
            float(y),
            cov,
            result.peak,
            result.peak_ratio,
            result.curvature,
            time.perf_counter() - started,
            stage,
            result.surface if keep_arrays else None,
            template if keep_arrays else None,
            self._edge_rays_body(template, mask, col0, row0, estimate),
            template_px,
            math.prod(correlation_dft_shape((window.height, window.width))),
        )

    def _edge_rays_body(
        self, template: np.ndarray, mask: np.ndarray, col0: int, row0: int, pose: TrajectoryPoint
    ) -> np.ndarray | None:
        """Unit rays (K, 3), body axes under ``pose``'s attitude, from the camera at ``pose`` to the
        template's edge pixels (template pixel (0, 0) at grid (col0, row0)) on the flat ground;
        at most :data:`MAX_EDGE_RAYS`, evenly spaced in raster order; None without an edge."""
        rows, cols = np.nonzero((template != 0) & (mask != 0))
        if rows.size == 0:
            return None
        pick = np.linspace(0, rows.size - 1, min(rows.size, MAX_EDGE_RAYS)).round().astype(np.intp)
        k = self.map_edges.decimation
        tile_col = (col0 + cols[pick] + 0.5) * k - 0.5
        tile_row = (row0 + rows[pick] + 0.5) * k - 0.5
        lat, lon = self.tile.pixel_to_latlon(tile_col.astype(np.float64), tile_row.astype(np.float64))
        ground = self.enu.from_geodetic(lat, lon, np.zeros_like(lat))
        camera = self.enu.from_geodetic(np.array(pose.lat_rad), np.array(pose.lon_rad), np.array(pose.alt_m))
        east_north_up = ground - camera.reshape(1, 3)
        ned = np.column_stack([east_north_up[:, 1], east_north_up[:, 0], -east_north_up[:, 2]])
        ned /= np.linalg.norm(ned, axis=1, keepdims=True)
        return np.asarray(ned @ rotation_body_to_ned(pose.rpy_rad))
