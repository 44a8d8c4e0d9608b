"""The calibrated AVL side of the camera's lens, and masked imagery, on test-written tiles."""

from __future__ import annotations

import dataclasses
import math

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
from harness.vision.avl import decimate, orthorectify
from harness.vision.preprocess import to_gray

ALT = 300.0
STRONG_LENS = {"k1": -0.25, "k2": 0.05, "p1": 0.002, "p2": -0.002}


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> tuple[MapTile, EnuFrame]:
    folder = tmp_path_factory.mktemp("lens")
    spec = SyntheticTileSpec(math.radians(-23.2), math.radians(-45.9), 0.5, (2048, 2048), 11)
    write_synthetic_pair(spec, folder / "map.tif", folder / "season.tif")
    tile = MapTile.open(folder / "map.tif")
    yield tile, EnuFrame(*tile.center_latlon)
    tile.close()


def _pose(enu: EnuFrame, east: float, north: float, yaw_deg: float = 25.0) -> TrajectoryPoint:
    lat, lon, _ = enu.to_geodetic(np.array([east, north, 0.0]))
    z = np.zeros(3)
    return TrajectoryPoint(0.0, float(lat), float(lon), ALT, z, np.radians([0.0, 0.0, yaw_deg]), z, z)


def _ncc(image: np.ndarray, rectified, map_gray: np.ndarray) -> float:
    """Pearson correlation of a rectified frame with the map under it, inside its mask (rim excluded)."""
    warped, mask, (col0, row0) = rectified
    patch = map_gray[row0 : row0 + warped.shape[0], col0 : col0 + warped.shape[1]].astype(float)
    inside = mask.astype(bool)
    inside[:4] = inside[-4:] = False
    inside[:, :4] = inside[:, -4:] = False
    return float(np.corrcoef(to_gray(warped).astype(float)[inside], patch[inside])[0, 1])


def test_orthorectify_undistorts_a_calibrated_camera(synthetic) -> None:
    tile, enu = synthetic
    gray = decimate(to_gray(tile.read_all()), 2)
    pose = _pose(enu, 200.0, 250.0)
    quiet = {"noise_std_dn": 0.0, "full_well_e": 0.0, "motion_blur": False}

    def rectified_ncc(config: CameraConfig, pinhole_avl: bool = False) -> float:
        renderer = CameraRenderer(config, tile, tile, enu, generator(0, "camera.noise"))
        frame = renderer.render(0, pose)
        assert frame.image is not None
        model = dataclasses.replace(renderer.model, distortion=(0.0,) * 5) if pinhole_avl else renderer.model
        rectified = orthorectify(frame.image, model, pose, tile, enu, 2)
        assert rectified is not None
        return _ncc(frame.image, rectified, gray)

    # The bound: what a pinhole camera reaches at the same pose (same sampling, optics, radiometry).
    # Undistorting only resamples once more, so a calibrated lens must come within 0.03 of it.
    pinhole = rectified_ncc(CameraConfig(**quiet, k1=0.0, k2=0.0))
    assert pinhole > 0.85
    assert rectified_ncc(CameraConfig(**quiet, **STRONG_LENS)) > pinhole - 0.03
    # Without the undistortion the corners sit up to ~14 px (7 grid px) off: well below the bound.
    assert rectified_ncc(CameraConfig(**quiet, **STRONG_LENS), pinhole_avl=True) < pinhole - 0.1


def test_undistorted_mask_covers_only_what_the_lens_saw(synthetic) -> None:
    tile, enu = synthetic
    renderer = CameraRenderer(CameraConfig(k1=0.2, k2=0.0), tile, tile, enu, generator(0, "camera.noise"))
    seen = renderer.model.undistorted_valid()
    # pincushion: the raw frame sees less than the pinhole frame at the corners, all of the centre
    assert seen[0, 0] == 0 and seen[120, 160] == 1 and 0.8 < seen.mean() < 1.0
    assert (
        CameraRenderer(CameraConfig(k1=0.0, k2=0.0), tile, tile, enu, generator(0, "camera.noise"))
        .model.undistorted_valid()
        .all()
    )


@pytest.fixture(scope="module")
def masked_tile(tmp_path_factory: pytest.TempPathFactory) -> tuple[MapTile, EnuFrame]:
    """A level-80 RGBA tile, 0.5 m pixels, whose western half is transparent (alpha 0) and black."""
    size, gsd = 1600, 0.5
    transform = Affine(gsd, 0, 400_000.0, 0, -gsd, 7_430_000.0)
    rgba = np.full((4, size, size), 80, np.uint8)
    rgba[3] = 255
    rgba[:, :, : size // 2] = 0
    path = tmp_path_factory.mktemp("mask") / "masked.tif"
    with rasterio.open(
        path, "w", driver="GTiff", width=size, height=size, count=4, dtype="uint8", crs="EPSG:31983",
        transform=transform, photometric="RGB", alpha="YES",
    ) as dst:  # fmt: skip
        dst.write(rgba)
    tile = MapTile.open(path)
    yield tile, EnuFrame(*tile.center_latlon)
    tile.close()


def test_masked_imagery_gives_a_frame_mask_and_does_not_bleed(masked_tile) -> None:
    tile, enu = masked_tile
    assert tile.has_mask
    config = CameraConfig(
        noise_std_dn=0.0, full_well_e=0.0, motion_blur=False, psf_sigma_px=1.5, vignetting=0.0, auto_exposure=False,
        white_balance_error=0.0, k1=0.0, k2=0.0,
    )  # fmt: skip
    renderer = CameraRenderer(config, tile, tile, enu, generator(0, "camera.noise"))
    lat, lon, _ = enu.to_geodetic(np.array([0.0, 0.0, 0.0]))
    z = np.zeros(3)
    frame = renderer.render(0, TrajectoryPoint(0.0, float(lat), float(lon), ALT, z, z, z, z))
    assert frame.image is not None and frame.mask is not None and frame.mask.dtype == np.uint8
    # heading north, the image's left half looks west: masked; the boundary column lies at the centre
    cols = np.nonzero(frame.mask.all(axis=0))[0]
    assert frame.mask[:, :150].sum() == 0 and cols.min() == pytest.approx(160, abs=1)
    # the valid pixels keep their level right up to the boundary, although the PSF spans it
    assert np.abs(frame.image[frame.mask == 1].astype(float) - 80.0).max() <= 0.5
