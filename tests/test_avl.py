"""The per-frame AVL pipeline on frames rendered from a synthetic tile."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from harness.flight.trajectory import TrajectoryPoint
from harness.geo.frames import EnuFrame
from harness.geo.synthetic import SyntheticTileSpec, write_synthetic_pair
from harness.geo.tile import MapTile
from harness.rng import generator
from harness.scenario import CameraConfig
from harness.sensors.camera import CameraModel, CameraRenderer, rotation_body_to_ned
from harness.vision.avl import MAX_EDGE_RAYS, AvlConfig, AvlPipeline, MatchingGrid, decimate, orthorectify
from harness.vision.edges import make_detector
from harness.vision.matching import MatchConfig
from harness.vision.preprocess import local_otsu_levels, otsu_threshold, to_gray

ALT = 300.0
TOL_PX = 2.0


@pytest.fixture(scope="module")
def tile_and_grid(tmp_path_factory: pytest.TempPathFactory):
    folder = tmp_path_factory.mktemp("avl")
    spec = SyntheticTileSpec(math.radians(-23.2), math.radians(-45.9), 0.5, (2048, 2048), 11)
    write_synthetic_pair(spec, folder / "map.tif", folder / "season.tif")
    tile = MapTile.open(folder / "map.tif")
    enu = EnuFrame(*tile.center_latlon)
    yield tile, enu, MatchingGrid.for_camera(tile, CameraModel.from_config(CameraConfig()), ALT)
    tile.close()


@pytest.fixture
def world(tile_and_grid):
    """The tile, its ENU frame, a camera and the matching grid. The camera is new in every test: its
    noise stream and auto exposure carry over from frame to frame, so a shared one would make a test's
    frames depend on which tests its pytest-xdist worker happened to run before it."""
    tile, enu, grid = tile_and_grid
    return tile, enu, CameraRenderer(CameraConfig(), tile, tile, enu, generator(11, "camera.noise")), grid


def _pose(enu: EnuFrame, east: float, north: float, rpy_deg=(0.0, 0.0, 30.0), alt: float = ALT) -> TrajectoryPoint:
    lat, lon, _ = enu.to_geodetic(np.array([east, north, 0.0]))
    z = np.zeros(3)
    return TrajectoryPoint(0.0, float(lat), float(lon), alt, np.array([39.0, 22.5, 0.0]), np.radians(rpy_deg), z, z)


def _pipeline(world, detector: str, matcher: str = "ncc") -> AvlPipeline:
    tile, enu, renderer, grid = world
    d = make_detector(detector)
    return AvlPipeline(d, grid.segment(d), tile, enu, renderer.model, AvlConfig(match=MatchConfig(matcher)))


def _error_px(world, fix, truth: TrajectoryPoint) -> float:
    tile = world[0]
    c1, r1 = tile.latlon_to_pixel(np.array(fix.lat_rad), np.array(fix.lon_rad))
    c0, r0 = tile.latlon_to_pixel(np.array(truth.lat_rad), np.array(truth.lon_rad))
    return float(np.hypot(c1 - c0, r1 - r0))


# Places over fields, roads and tree rows (this small tile's pasture and lake lie west and south).
SPOTS = [(200.0, 250.0), (250.0, -200.0), (150.0, 150.0)]


@pytest.mark.parametrize("detector", ["svr-float", "svr-fixed", "canny", "sobel"])
def test_true_prior_gives_fixes_within_two_pixels(world, detector: str) -> None:
    tile, enu, renderer, _ = world
    pipeline = _pipeline(world, detector)
    accepted = 0
    for i, (e, n) in enumerate(SPOTS):
        truth = _pose(enu, e, n)
        fix = pipeline.process(renderer.render(i, truth), truth, 10.0)
        if fix.accepted:
            accepted += 1
            assert _error_px(world, fix, truth) < TOL_PX
            assert fix.latency_s > 0 and set(fix.stage_s) == {"orthorectify", "gray", "edges", "correlate"}
            assert np.all(np.linalg.eigvalsh(fix.covariance_m2) > 0)
    assert accepted >= 2


@pytest.mark.parametrize("detector", ["svr-float", "canny"])
def test_a_wrong_prior_is_corrected(world, detector: str) -> None:
    _, enu, renderer, _ = world
    pipeline = _pipeline(world, detector)
    truth = _pose(enu, *SPOTS[0])
    prior = _pose(enu, SPOTS[0][0] + 14.0, SPOTS[0][1] - 9.0)  # 14 m east, 9 m south of the truth
    fix = pipeline.process(renderer.render(0, truth), prior, 10.0)
    assert fix.accepted, fix.reason
    assert _error_px(world, fix, truth) < TOL_PX


def test_search_window_follows_the_predicted_uncertainty(world) -> None:
    _, enu, renderer, _ = world
    pipeline = _pipeline(world, "canny")
    truth = _pose(enu, *SPOTS[1])
    frame = renderer.render(0, truth)
    tight = pipeline.process(frame, truth, 5.0, keep_arrays=True)
    loose = pipeline.process(frame, truth, 40.0, keep_arrays=True)
    assert tight.surface is not None and loose.surface is not None
    assert loose.surface.shape[0] > 3 * tight.surface.shape[0]
    # the work a processor model charges: the template's pixels, the padded search window's DFT points
    assert tight.template_edges is not None and tight.template_px == tight.template_edges.size == loose.template_px
    for fix in (tight, loose):
        window = (
            fix.surface.shape[0] + fix.template_edges.shape[0] - 1,
            fix.surface.shape[1] + fix.template_edges.shape[1] - 1,
        )
        assert fix.dft_points == cv2.getOptimalDFTSize(window[0]) * cv2.getOptimalDFTSize(window[1])
    assert loose.dft_points > 1.5 * tight.dft_points  # the wider search costs more
    # from a prior 30 m off, a tight window cannot reach the true position; a window as wide as the
    # predicted uncertainty says it should be finds it
    far = _pose(enu, SPOTS[1][0] + 30.0, SPOTS[1][1])
    unreachable = pipeline.process(frame, far, 5.0)
    assert not (unreachable.accepted and _error_px(world, unreachable, truth) < TOL_PX)
    found = pipeline.process(frame, far, 15.0)
    assert found.accepted, found.reason
    assert _error_px(world, found, truth) < TOL_PX


@pytest.mark.parametrize("detector", ["canny", "sobel"])
def test_windows_without_the_true_position_rarely_give_an_accepted_fix(world, detector: str) -> None:
    """Priors 25 to 45 m off with a 5 m uncertainty: the window holds no true match, so every accepted
    fix is wrong. One surface's gates cannot refuse them all (a peak of noise can stand out; the
    fix-to-fix and solution-separation checks of harness.vision.integrity are the next guard), but
    they must refuse nearly all. Measured on an AMD EPYC (session 17): Canny 0 and Sobel 2 of 96,
    and 47 and 46 without the weak-peak and ambiguity gates. (A single such prior is no test: with
    the camera once shared by the module, one 30 m off scored peak ratios 1.01 to 1.17 here
    depending on how many frames the camera had rendered before, and above 1.2, an accepted fix
    28 m wrong, on the CI run.)"""
    tile, enu, renderer, grid = world

    def wrong_accepted(config: MatchConfig) -> int:
        d = make_detector(detector)
        pipeline = AvlPipeline(d, grid.segment(d), tile, enu, renderer.model, AvlConfig(match=config))
        wrong = 0
        for i, spot in enumerate(SPOTS):
            truth = _pose(enu, *spot)
            frame = renderer.render(i, truth)
            for bearing in np.arange(8) * math.pi / 4:
                for distance in (25.0, 30.0, 35.0, 45.0):
                    prior = _pose(enu, spot[0] + distance * math.cos(bearing), spot[1] + distance * math.sin(bearing))
                    fix = pipeline.process(frame, prior, 5.0)
                    wrong += fix.accepted and _error_px(world, fix, truth) > TOL_PX
        return wrong

    assert wrong_accepted(MatchConfig()) <= 5
    assert wrong_accepted(MatchConfig(min_peak=1e-3, min_peak_ratio=1.0001)) >= 30


def test_banked_frame_is_accurate_after_orthorectification_or_rejected(world) -> None:
    _, enu, renderer, _ = world
    pipeline = _pipeline(world, "canny")
    truth = _pose(enu, 100.0, -100.0, rpy_deg=(20.0, 3.0, 75.0))  # the view falls ~110 m to the left
    fix = pipeline.process(renderer.render(0, truth), truth, 10.0)
    assert fix.accepted, fix.reason
    assert _error_px(world, fix, truth) < TOL_PX


@pytest.mark.parametrize("decimation", [1, 2])
def test_orthorectified_nadir_frame_lies_on_the_map(world, decimation: int) -> None:
    tile, enu, renderer, _ = world
    gray = decimate(to_gray(tile.read_all()), decimation)
    truth = _pose(enu, *SPOTS[0], rpy_deg=(0.0, 0.0, 0.0))
    frame = renderer.render(0, truth)
    assert frame.image is not None
    rectified = orthorectify(frame.image, renderer.model, truth, tile, enu, decimation)
    assert rectified is not None
    warped, mask, (col0, row0) = rectified
    patch = gray[row0 : row0 + warped.shape[0], col0 : col0 + warped.shape[1]].astype(float)
    inside = mask.astype(bool)
    inside[:4] = inside[-4:] = False
    inside[:, :4] = inside[:, -4:] = False
    a, b = to_gray(warped).astype(float)[inside], patch[inside]
    assert np.corrcoef(a, b)[0, 1] > 0.9


def test_frames_without_an_image_or_features_are_rejected(world) -> None:
    _, enu, renderer, _ = world
    pipeline = _pipeline(world, "svr-float")
    invalid = renderer.render(0, _pose(enu, 990.0, 0.0))
    fix = pipeline.process(invalid, _pose(enu, 990.0, 0.0), 10.0)
    assert not fix.accepted and fix.reason.startswith("no image") and math.isnan(fix.lat_rad)


def test_map_and_frame_detectors_must_agree(world) -> None:
    tile, enu, renderer, grid = world
    with pytest.raises(ValueError, match="segmented by"):
        AvlPipeline(make_detector("canny"), grid.segment(make_detector("sobel")), tile, enu, renderer.model)


def test_matching_grid_follows_the_camera_resolution(world) -> None:
    tile, _, renderer, grid = world
    # 300 m, 60 deg over 320 px: 1.08 m/px on the ground, so the 0.5 m map is decimated by 2
    assert renderer.model.nadir_gsd_m(ALT) == pytest.approx(2 * ALT * math.tan(math.radians(30)) / 320)
    assert grid.decimation == 2 and grid.gray.shape == (tile.height // 2, tile.width // 2)
    assert grid.footprint_px == pytest.approx(math.sqrt(346.4 * 259.8) / 1.0, abs=2)
    assert MatchingGrid.for_camera(tile, renderer.model, 100.0).decimation == 1


def test_local_otsu_follows_a_footprint_not_the_whole_map() -> None:
    gray = np.zeros((400, 800), np.uint8)
    gray[:, :400] = np.where(np.arange(400) % 40 < 20, 40, 90)[None, :]  # dark half: split near 65
    gray[:, 400:] = np.where(np.arange(400) % 40 < 20, 160, 230)[None, :]  # bright half: split near 195
    levels = local_otsu_levels(gray, 200)
    assert 40 <= levels[200, 100] < 90 and 160 <= levels[200, 700] < 230
    assert otsu_threshold(gray) >= 90  # one global level turns the whole dark half to 0


def test_decimated_grid_cells_are_exact_blocks_of_map_pixels_whatever_the_map_size() -> None:
    """Grid pixel (c, r) is the mean of map pixels 3c..3c+2 even when the map is not a multiple of 3:
    resizing 301 px to 100 would average cells 3.01 px wide and drift towards the far edge."""
    rng = np.random.default_rng(4)
    gray = rng.integers(0, 256, size=(302, 301), dtype=np.uint8)
    grid = decimate(gray, 3)
    assert grid.shape == (100, 100)
    expected = gray[:300, :300].reshape(100, 3, 100, 3).astype(float).mean(axis=(1, 3))
    assert np.max(np.abs(grid - expected)) <= 0.5 + 1e-9  # rounded to uint8


def test_svr_float_hm_matches_the_frame_levels_to_the_map_under_its_footprint(world) -> None:
    """A strong radiometric change (gamma 2.2, darker): svr-float-hm's frame, before Otsu, has the
    grey-level distribution of the map patch under the footprint (its median within 2 levels)."""
    tile, enu, renderer, grid = world
    truth = _pose(enu, *SPOTS[0], rpy_deg=(0.0, 0.0, 0.0))
    frame = renderer.render(0, truth)
    assert frame.image is not None
    dark = np.clip(255.0 * (frame.image / 255.0) ** 2.2 * 0.8, 0, 255).astype(np.uint8)
    pipeline = _pipeline(world, "svr-float-hm")
    rectified = orthorectify(dark, renderer.model, truth, tile, enu, grid.decimation)
    assert rectified is not None
    warped, mask, (col0, row0) = rectified
    matched = pipeline._matched_to_map(to_gray(warped), mask, col0, row0)
    patch = grid.gray[row0 : row0 + mask.shape[0], col0 : col0 + mask.shape[1]]
    inside = mask.astype(bool)
    assert abs(float(np.median(matched[inside])) - float(np.median(patch[inside]))) <= 2.0
    assert abs(float(np.median(to_gray(warped)[inside])) - float(np.median(patch[inside]))) > 20.0
    fix = pipeline.process(dataclasses.replace(frame, image=dark), truth, 10.0)
    assert fix.accepted, fix.reason
    assert _error_px(world, fix, truth) < TOL_PX


def test_a_fix_carries_the_rays_through_its_template_edges(world) -> None:
    """Each of the fix's rays, cast from the pose it was given, meets the ground at the centre of an
    edge pixel of its template (the ground the matcher aligned): what the filter's attitude and
    height Jacobian average over. A banked view looks ~110 m to the left, so do its rays."""
    tile, enu, renderer, grid = world
    pipeline = _pipeline(world, "canny")
    pose = _pose(enu, 100.0, -100.0, rpy_deg=(20.0, 3.0, 75.0))
    fix = pipeline.process(renderer.render(0, pose), pose, 10.0, keep_arrays=True)
    assert fix.accepted and fix.edge_rays_body is not None and fix.template_edges is not None
    rays = fix.edge_rays_body
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    ned = rays @ rotation_body_to_ned(pose.rpy_rad).T
    camera = enu.from_geodetic(np.array(pose.lat_rad), np.array(pose.lon_rad), np.array(pose.alt_m))
    reach = -camera[2] / -ned[:, 2]  # ENU up of the camera over the ray's down component
    ground_en = camera[:2] + reach[:, None] * ned[:, [1, 0]]
    lat, lon, _ = enu.to_geodetic(np.column_stack([ground_en, np.zeros(len(ground_en))]))
    col, row = tile.latlon_to_pixel(lat, lon)
    k = grid.decimation
    grid_col, grid_row = (col + 0.5) / k - 0.5, (row + 0.5) / k - 0.5
    np.testing.assert_allclose(grid_col, np.round(grid_col), atol=0.02)  # pixel centres ...
    np.testing.assert_allclose(grid_row, np.round(grid_row), atol=0.02)
    rectified = orthorectify(renderer.render(0, pose).image, renderer.model, pose, tile, enu, k)
    assert rectified is not None
    col0, row0 = rectified[2]
    edges = fix.template_edges[np.round(grid_row).astype(int) - row0, np.round(grid_col).astype(int) - col0]
    assert np.all(edges != 0)  # ... of edge pixels
    assert len(rays) == min(MAX_EDGE_RAYS, int(np.count_nonzero(fix.template_edges & rectified[1])))
    offset = ground_en.mean(axis=0) - enu.ground_en_m(pose.lat_rad, pose.lon_rad)
    assert 60.0 < float(np.hypot(*offset)) < 160.0
