"""Nodata, alpha bands and masks of the map are honoured: tile validity, Otsu, map edges,
correlation and the skip rule of mostly masked frames, on tiles with a nodata wedge."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import rasterio
from affine import Affine

from harness.flight.trajectory import TrajectoryPoint
from harness.geo.frames import EnuFrame
from harness.geo.synthetic import SyntheticTileSpec, write_synthetic_pair
from harness.geo.tile import MapTile
from harness.rng import generator
from harness.scenario import CameraConfig
from harness.sensors.camera import CameraRenderer
from harness.vision.avl import (
    AvlConfig,
    AvlPipeline,
    MatchingGrid,
    frame_validity,
    grid_validity,
    masked_footprint_reason,
    orthorectify,
)
from harness.vision.edges import make_detector
from harness.vision.edges.base import MASK_RIM_PX
from harness.vision.matching import MatchConfig, Matcher, SearchWindow, match
from harness.vision.preprocess import binarise, local_otsu_levels, otsu_threshold

WEDGE_FRACTION = 0.2  # of the tile
UTM = Affine(0.5, 0, 420_000.0, 0, -0.5, 7_434_000.0)
ALT = 300.0
DETECTORS = ["svr-float", "svr-fixed", "canny", "sobel"]


def wedge(shape: tuple[int, int], fraction: float = WEDGE_FRACTION) -> np.ndarray:
    """Boolean (H, W): a right triangle in the top-right corner covering ``fraction`` of the image."""
    h, w = shape
    rows, cols = np.mgrid[0:h, 0:w]
    leg = math.sqrt(2.0 * fraction) * min(h, w)
    return (w - 1 - cols) + rows < leg


def write_masked(path: Path, rgb: np.ndarray, invalid: np.ndarray, kind: str, dtype: str = "uint8") -> Path:
    """Write RGB (H, W, 3) as a GeoTIFF whose ``invalid`` pixels are nodata (0), transparent (alpha
    band 0) or outside an internal mask, after lifting valid pixels off 0."""
    h, w, _ = rgb.shape
    bands = np.moveaxis(np.maximum(rgb, 1), -1, 0).astype(dtype)
    bands[:, invalid] = 0
    profile = {"driver": "GTiff", "width": w, "height": h, "dtype": dtype, "crs": "EPSG:31983", "transform": UTM}
    if kind == "alpha":
        alpha = np.where(invalid, 0, np.iinfo(dtype).max).astype(dtype)[None]
        with rasterio.open(path, "w", count=4, **profile) as dst:
            dst.write(np.concatenate([bands, alpha]))
    elif kind == "nodata":
        with rasterio.open(path, "w", count=3, nodata=0, **profile) as dst:
            dst.write(bands)
    else:
        with rasterio.Env(GDAL_TIFF_INTERNAL_MASK=True), rasterio.open(path, "w", count=3, **profile) as dst:
            dst.write(bands)
            dst.write_mask(np.where(invalid, 0, 255).astype(np.uint8))
    return path


@pytest.mark.parametrize("kind", ["nodata", "alpha", "mask"])
def test_tile_validity_from_nodata_alpha_and_mask(tmp_path: Path, kind: str) -> None:
    rgb = np.full((96, 128, 3), 120, np.uint8)
    invalid = wedge(rgb.shape[:2])
    path = write_masked(tmp_path / f"{kind}.tif", rgb, invalid, kind)
    with MapTile.open(path) as tile:
        assert tile.has_mask
        np.testing.assert_array_equal(tile.read_all_valid(), (~invalid).astype(np.float32))
        expected = cv2.resize((~invalid).astype(np.float32), (32, 24), interpolation=cv2.INTER_AREA)
        fraction = tile.read_valid_window(0, 0, 128, 96, out_shape=(24, 32))
        assert fraction.dtype == np.float32 and fraction.shape == (24, 32)
        np.testing.assert_allclose(fraction, expected, atol=1e-6)
        assert np.any((fraction > 0.0) & (fraction < 1.0 - 1e-3))  # cells straddling the wedge border
        # averaging down never lets invalid pixels darken valid ones: every partly valid cell reads 120
        decimated = tile.read_window(0, 0, 128, 96, out_shape=(24, 32))
        assert np.all(decimated[fraction > 0] == 120) and np.all(decimated[fraction == 0] == 0)
        unloaded = tile.read_window(16, 8, 64, 48, out_shape=(12, 16)), tile.read_valid_window(16, 8, 64, 48, (12, 16))
        tile.load()
        loaded = tile.read_window(16, 8, 64, 48, out_shape=(12, 16)), tile.read_valid_window(16, 8, 64, 48, (12, 16))
        np.testing.assert_array_equal(loaded[0], unloaded[0])
        np.testing.assert_array_equal(loaded[1], unloaded[1])
        assert np.all(tile.read_all()[invalid] == 0) and np.all(tile.read_all()[~invalid] == 120)


def test_tile_without_mask_is_all_valid(tmp_path: Path) -> None:
    rgb = np.zeros((40, 60, 3), np.uint8)  # black, but no nodata declared: valid ground
    path = tmp_path / "plain.tif"
    with rasterio.open(
        path, "w", driver="GTiff", width=60, height=40, count=3, dtype="uint8", crs="EPSG:31983", transform=UTM
    ) as dst:
        dst.write(np.moveaxis(rgb, -1, 0))
    with MapTile.open(path) as tile:
        assert not tile.has_mask
        assert np.all(tile.read_valid_window(4, 4, 20, 10, out_shape=(5, 10)) == 1.0)
        assert tile.read_all_valid().shape == (40, 60)


def test_otsu_levels_ignore_masked_pixels() -> None:
    rng = np.random.default_rng(3)
    gray = np.where(rng.random((200, 240)) < 0.5, 60, 100).astype(np.uint8)  # valid part: 60 / 100
    invalid = wedge(gray.shape, 0.3)
    gray[invalid] = 200  # whatever the masked pixels hold
    valid = (~invalid).astype(np.uint8)
    # Otsu's level of two values is the lower one; with the wedge's 200s it would split 60, 100 | 200
    assert otsu_threshold(gray, valid) == 60
    assert otsu_threshold(gray) == 100
    levels = local_otsu_levels(gray, 64, valid)
    np.testing.assert_allclose(levels, 60.0, atol=1e-3)
    assert np.abs(local_otsu_levels(gray, 64) - 60.0).max() > 20.0  # unmasked, the wedge moves them
    # (a level interpolated between equal levels may sit one float32 ulp below 60)
    bright = gray[~invalid] == 100
    assert np.mean(binarise(gray, valid, block_px=64)[~invalid] != bright) < 1e-3
    assert np.mean(binarise(gray, block_px=64)[~invalid] != bright) > 0.05


@pytest.fixture(scope="module")
def wedge_world(tmp_path_factory: pytest.TempPathFactory):
    """A 2048^2 synthetic tile with a nodata wedge over 20 % of it, its unmasked twin, and a camera."""
    folder = tmp_path_factory.mktemp("wedge")
    spec = SyntheticTileSpec(math.radians(-23.2), math.radians(-45.9), 0.5, (2048, 2048), 11)
    write_synthetic_pair(spec, folder / "map.tif", folder / "season.tif")
    with rasterio.open(folder / "map.tif") as src:
        rgb = np.moveaxis(src.read([1, 2, 3]), 0, -1)
    invalid = wedge(rgb.shape[:2])
    tile = MapTile.open(write_masked(folder / "wedge.tif", rgb, invalid, "nodata"))
    tile.load()
    enu = EnuFrame(*tile.center_latlon)
    renderer = CameraRenderer(CameraConfig(), tile, tile, enu, generator(11, "camera.noise"))
    grid = MatchingGrid.for_camera(tile, renderer.model, ALT)
    yield tile, enu, renderer, grid, invalid
    tile.close()


def test_grid_validity_is_the_wholly_valid_cells(wedge_world) -> None:
    tile, _, _, grid, invalid = wedge_world
    assert grid.valid is not None and grid.valid.shape == grid.gray.shape
    k = grid.decimation
    cells = (~invalid).reshape(2048 // k, k, 2048 // k, k).all(axis=(1, 3))
    np.testing.assert_array_equal(grid.valid, cells.astype(np.uint8))
    assert abs(1.0 - grid.valid.mean() - WEDGE_FRACTION) < 0.01
    np.testing.assert_array_equal(grid_validity(np.ones((9, 12), np.float32), 3), np.ones((3, 4), np.uint8))


def _distance_to_invalid(valid: np.ndarray) -> np.ndarray:
    """Grid px from every pixel to the nearest invalid one (0 on invalid pixels)."""
    return cv2.distanceTransform(valid.astype(np.uint8), cv2.DIST_L2, 5)


@pytest.mark.parametrize("detector", DETECTORS)
def test_map_edges_are_zero_on_and_near_the_wedge(wedge_world, detector: str) -> None:
    _, _, _, grid, _ = wedge_world
    d = make_detector(detector)
    edges = grid.segment(d)
    assert edges.valid is grid.valid
    distance = _distance_to_invalid(grid.valid)
    assert not edges.edges[distance <= MASK_RIM_PX].any()
    # no line of edges along the wedge border: just beyond the rim the density is the scene's
    band = (distance > MASK_RIM_PX) & (distance <= MASK_RIM_PX + 2)
    scene = distance > 20
    assert edges.edges[band].mean() < 2.0 * edges.edges[scene].mean() + 0.02
    # whereas reading the wedge as black ground draws its border as an edge
    unmasked = d.segment_map(grid.gray, grid.footprint_px)
    border = (distance > 0) & (distance <= 2)
    assert unmasked[border].mean() > 0.3


@pytest.mark.parametrize("matcher", ["ccorr", "ncc"])
def test_correlation_ignores_masked_map_pixels(matcher: Matcher) -> None:
    """The camera sees the whole ground; the map is masked over 45 % of the true position. A decoy
    elsewhere repeats 60 % of the template: zero-filling ("ccorr") prefers it, the mask does not."""
    rng = np.random.default_rng(5)
    noise = cv2.GaussianBlur(rng.standard_normal((400, 400)).astype(np.float32), (0, 0), 3.0)
    inside = (noise > 0).astype(np.uint8)
    ground = inside - cv2.erode(inside, np.ones((3, 3), np.uint8))
    true_col, true_row, decoy_col, decoy_row, size = 100, 120, 200, 150, (80, 100)
    template = ground[true_row : true_row + size[0], true_col : true_col + size[1]].copy()
    map_edges = ground.copy()
    map_valid = np.ones_like(ground)
    hidden = (slice(true_row, true_row + size[0]), slice(true_col + 55, true_col + size[1]))
    map_valid[hidden] = 0
    map_edges[hidden] = 0  # what the map's segmentation gives there (edges are 0 where invalid)
    map_edges[decoy_row : decoy_row + size[0], decoy_col : decoy_col + 60] = template[:, :60]
    window = SearchWindow(60, 90, 280, 160)
    config = MatchConfig(matcher)
    masked = match(map_edges, template, None, window, 0.0, 0.0, config, map_valid=map_valid)
    zero_filled = match(map_edges, template, None, window, 0.0, 0.0, config)
    assert masked.accepted, masked.reason
    assert abs(masked.col - true_col) < 0.5 and abs(masked.row - true_row) < 0.5
    assert masked.peak == pytest.approx(1.0)
    assert zero_filled.peak < 0.8
    if matcher == "ccorr":
        assert abs(zero_filled.col - decoy_col) < 1.0 and abs(zero_filled.row - decoy_row) < 1.0


def _pose(enu: EnuFrame, east: float, north: float) -> TrajectoryPoint:
    lat, lon, _ = enu.to_geodetic(np.array([east, north, 0.0]))
    z = np.zeros(3)
    return TrajectoryPoint(
        0.0, float(lat), float(lon), ALT, np.array([39.0, 22.5, 0.0]), np.radians([0.0, 0.0, 30.0]), z, z
    )


# The wedge covers the tile's north-east corner: 280 m east and 280 m north of the centre is
# inside it (the footprint still on the tile); the west half of the tile is clear of it.
OVER_WEDGE, CLEAR = (280.0, 280.0), (-200.0, 150.0)


def _footprint_check(wedge_world, east: float, north: float, frame_mask: np.ndarray | None = None):
    tile, enu, renderer, grid, _ = wedge_world
    pose = _pose(enu, east, north)
    rectified = orthorectify(np.zeros((240, 320, 3), np.uint8), renderer.model, pose, tile, enu, grid.decimation)
    assert rectified is not None
    _, footprint, (col0, row0) = rectified
    validity = frame_validity(footprint, frame_mask, renderer.model, pose, tile, enu, grid.decimation)
    return footprint, validity, masked_footprint_reason(footprint, validity, grid.valid, col0, row0)


def test_footprint_over_the_wedge_has_the_reason(wedge_world) -> None:
    _, validity, reason = _footprint_check(wedge_world, *OVER_WEDGE)
    assert reason is not None and reason.startswith("footprint mostly masked (")
    assert float(reason.split("(")[1].split(" %")[0]) > 50.0
    footprint, validity, reason = _footprint_check(wedge_world, *CLEAR)
    assert reason is None and np.array_equal(validity, footprint)


def test_frame_mask_is_warped_into_the_validity(wedge_world) -> None:
    frame_mask = np.ones((240, 320), np.uint8)
    frame_mask[:, :128] = 0  # the left 40 % of the image is, say, the aircraft's own gear
    footprint, validity, reason = _footprint_check(wedge_world, *CLEAR, frame_mask)
    kept = np.count_nonzero(validity) / np.count_nonzero(footprint)
    assert 0.55 < kept < 0.65 and reason is None
    assert not np.any(validity & (1 - footprint))
    frame_mask[:, :200] = 0  # 62 % masked in the frame, clear on the map
    _, _, reason = _footprint_check(wedge_world, *CLEAR, frame_mask)
    assert reason is not None and reason.startswith("footprint mostly masked")


def test_pipeline_skips_a_frame_over_the_wedge(wedge_world) -> None:
    tile, enu, renderer, grid, _ = wedge_world
    detector = make_detector("svr-float")
    pipeline = AvlPipeline(detector, grid.segment(detector), tile, enu, renderer.model, AvlConfig())
    truth = _pose(enu, *OVER_WEDGE)
    fix = pipeline.process(renderer.render(0, truth), truth, 10.0)
    assert not fix.accepted and fix.reason.startswith("footprint mostly masked (")
    truth = _pose(enu, *CLEAR)
    fix = pipeline.process(renderer.render(1, truth), truth, 10.0)
    assert not fix.reason.startswith("footprint mostly masked")
