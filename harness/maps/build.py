"""Build the committed real-imagery map / camera tiles in harness/maps/ from their checked sources.

Run from the repository root:  .venv/bin/python harness/maps/build.py
(optionally --src DIR, repeatable; default /work/shared/data/real-maps and /work/town_candidate, or
$REAL_MAPS_SRC).

For every area it writes a MAP tile and one or more CAMERA tiles of another date / sensor:
GeoTIFF, uint8, 1 band (gray) or 3 bands, north-up, with the source's CRS, deflate-compressed.

* Every source file is checked against its SHA-256 first; a mismatch stops the build.
* The map tile is a window of its source on the source's own pixel grid (no resampling).
* A camera tile is the window of its own source (own CRS, own grid, no resampling) that covers the
  map tile's bounds; it is not warped onto the map grid (the harness renders the camera through lat/lon).
* Contrast: per band, a linear stretch from the 0.5 and 99.5 percentiles of the VALID pixels of that
  output file, mapped onto 1..255 (clipped).  0 is reserved for nodata and is set as the GeoTIFF nodata.
* Nodata: a source pixel is invalid where any used band is non-finite (-inf in the Landsat 9 file),
  equals the source nodata value, or is 0 in the AROSICS JPEG2000 files (their fill outside the
  swath; they declare no nodata).  Invalid pixels are written as 0.
* Co-registration: the camera is resampled (bilinear) onto the map grid, the gradient magnitude of
  both is phase-correlated (cv2.phaseCorrelate, Hanning window, invalid pixels set to 0), and the
  offset is printed in metres.  Where CORRECT is set for an area the camera tile's geotransform is
  translated by the measured offset (stated in harness/maps/README.md) and the offset measured again.
The build is deterministic: same sources, same bytes.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import rasterio
from rasterio.enums import Resampling
from rasterio.transform import Affine
from rasterio.warp import reproject, transform_bounds
from rasterio.windows import Window, from_bounds

HERE = Path(__file__).resolve().parent

SHA256 = {
    "2023-06-30-22-01-55_L9_ms.tif": "7764a3cdad4fee06820fbd1df47a30e0112a9645ca1883def5557e6353649147",
    "2023-10-09-22-28-02_S2_ms.tif": "e75ec18108a49e4726e2a17765ada09253d88e0c5f1c81e51701beb39cf48def",
    "opengeos_landsat_1985.tif": "32676315c2a365776fac49e549377ea3f36345b645dacfab074ca51c4bdce13a",
    "opengeos_landsat_2000.tif": "63a35f6f01c37b01831b9cf01c919ce03b1410bdce7526aabdfbfd26be960a8d",
    "opengeos_landsat_2020.tif": "47d49b578bf64701f4b23fbe48096ae148e3b5f9e2e6e1e7e55354b0348faeab",
    "ref_S2A_20160608T153121_T33UUU_sub.jp2": "6a11b3566a0264fe328fdc0c86b28d594a79e5bfc7c09ea4dc479a4b8ecbf118",
    "riohist_landsat_reference1.tif": "eb32beb87906df80710b5e06fa9a643060d8067aae3aa1b710864e63c05afe24",
    "riohist_naip2014_source1.tif": "bc12e3aee4606c3770a8abd600178bb0102fac529b6a1c793080ac96ed9daea2",
    "tgt_S2A_20160529T153631_T33UUU_sub.jp2": "d5e90a68fa7c391ce294feec1450ecf1d41293c16ca9d80aa52d5f97d25a541a",
    "telluric_overlap1.tif": "ba078c4af13d93c9719c8f406fdd0234b3a431001668e20684cf7a93f3d26c60",
    "telluric_overlap2.tif": "ae4981226e877a156774cffe4d73eaf26930727f5f9b405efc2b81f15f70f004",
}

LOW_PCT, HIGH_PCT = 0.5, 99.5


@dataclass
class Source:
    name: str
    bands: tuple[int, ...]
    zero_is_nodata: bool = False  # fill value 0 in a file that declares no nodata
    dataset_mask: bool = False  # honour GDAL's dataset mask (the telluric files: exactly their all-zero pixels)


@dataclass
class Area:
    key: str
    map_src: Source
    map_out: str
    cameras: list[tuple[Source, str]]
    bounds: tuple[float, float, float, float] | None = None  # map crop in the map CRS; None: whole file
    correct: bool = False  # translate the camera geotransform by the measured offset
    notes: dict = field(default_factory=dict)


AREAS = [
    # Brandenburg farmland with villages (the clear, south-west part of the 2016-05-29 scene).
    Area(
        "brandenburg",
        Source("ref_S2A_20160608T153121_T33UUU_sub.jp2", (1,), zero_is_nodata=True),
        "brandenburg_s2_20160608_map.tif",
        [
            (
                Source("tgt_S2A_20160529T153631_T33UUU_sub.jp2", (1,), zero_is_nodata=True),
                "brandenburg_s2_20160529_camera.tif",
            )
        ],
        bounds=(339500.0, 5840000.0, 349500.0, 5850000.0),
        correct=True,
    ),
    # Idaho / Utah hills: NAIP 2014 (resampled to 10 m) vs a Landsat composite (~30 m, Web Mercator).
    Area(
        "idaho",
        Source("riohist_naip2014_source1.tif", (1, 2, 3)),
        "idaho_naip2014_map.tif",
        [(Source("riohist_landsat_reference1.tif", (1, 2, 3)), "idaho_landsat_camera.tif")],
    ),
    # West Alaska coast (low texture): Sentinel-2 2023-10-09 map, Landsat 9 2023-06-30 camera.
    Area(
        "alaska",
        Source("2023-10-09-22-28-02_S2_ms.tif", (3, 2, 1)),
        "alaska_s2_20231009_map.tif",
        [(Source("2023-06-30-22-01-55_L9_ms.tif", (3, 2, 1)), "alaska_l9_20230630_camera.tif")],
        bounds=None,  # set at run time to the overlap of the two footprints
    ),
    # Formello, north of Rome (a town with suburbs, roads, an industrial estate): two satellite passes
    # (satellogic/telluric test rasters, Web Mercator 10 m). Crop: columns 371..771, rows 41..631 of
    # overlap1, the largest rectangle found (10 px steps) that is >= 97 % valid in both footprints.
    Area(
        "formello",
        Source("telluric_overlap1.tif", (1, 2, 3), dataset_mask=True),
        "formello_pass1_map.tif",
        [(Source("telluric_overlap2.tif", (1, 2, 3), dataset_mask=True), "formello_pass2_camera.tif")],
        bounds=(1376964.911741953, 5167621.043753583, 1380964.8326557856, 5173521.1604079865),
        correct=True,
    ),
    # Ucayali, Peru (forest clearing around Pucallpa; a change case): Landsat 2020 map, 2000 and 1985 cameras.
    Area(
        "ucayali",
        Source("opengeos_landsat_2020.tif", (1, 2, 3)),
        "ucayali_landsat2020_map.tif",
        [
            (Source("opengeos_landsat_2000.tif", (1, 2, 3)), "ucayali_landsat2000_camera.tif"),
            (Source("opengeos_landsat_1985.tif", (1, 2, 3)), "ucayali_landsat1985_camera.tif"),
        ],
    ),
]


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def locate(name: str, src_dirs: list[Path]) -> Path:
    """The source file ``name`` in the first of ``src_dirs`` that holds it (else in the first)."""
    return next((d / name for d in src_dirs if (d / name).is_file()), src_dirs[0] / name)


def check_sources(src_dirs: list[Path]) -> None:
    bad = []
    for name, want in SHA256.items():
        p = locate(name, src_dirs)
        got = sha256(p) if p.is_file() else "missing"
        if got != want:
            bad.append(f"{p}: sha256 {got}, expected {want}")
    if bad:
        sys.exit("source check failed:\n  " + "\n  ".join(bad))
    print(f"sources OK ({len(SHA256)} files, SHA-256 checked) in {', '.join(map(str, src_dirs))}")


def read_window(ds, src: Source, window: Window):
    data = ds.read(list(src.bands), window=window, boundless=False).astype(np.float64)
    valid = np.all(np.isfinite(data), axis=0)
    if ds.nodata is not None and np.isfinite(ds.nodata):
        valid &= np.all(data != ds.nodata, axis=0)
    if src.zero_is_nodata:
        valid &= np.all(data != 0, axis=0)
    if src.dataset_mask:
        valid &= ds.dataset_mask(window=window) > 0
    return data, valid


def stretch(data: np.ndarray, valid: np.ndarray):
    out = np.zeros(data.shape, np.uint8)
    limits = []
    for i, band in enumerate(data):
        v = band[valid]
        lo, hi = np.percentile(v, [LOW_PCT, HIGH_PCT])
        scaled = 1.0 + (band - lo) / max(hi - lo, 1e-12) * 254.0
        out[i] = np.where(valid, np.clip(np.rint(np.nan_to_num(scaled, nan=1.0, posinf=255, neginf=1)), 1, 255), 0)
        limits.append((float(lo), float(hi)))
    return out, limits


def write(path: Path, pixels: np.ndarray, crs, transform: Affine) -> None:
    profile = dict(
        driver="GTiff",
        width=pixels.shape[2],
        height=pixels.shape[1],
        count=pixels.shape[0],
        dtype="uint8",
        crs=crs,
        transform=transform,
        nodata=0,
        compress="deflate",
        predictor=2,
        tiled=True,
        blockxsize=256,
        blockysize=256,
        interleave="pixel",
    )
    if pixels.shape[0] == 3:
        profile["photometric"] = "RGB"
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(pixels)


def gradient(gray: np.ndarray, valid: np.ndarray) -> np.ndarray:
    g = gray.astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.hypot(gx, gy)
    inner = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0  # drop edges of the footprint
    mag[~inner] = 0.0
    return mag


def measure_offset(map_path: Path, cam_path: Path):
    """Offset (east, north) in metres of the camera content relative to the map, and the peak response."""
    with rasterio.open(map_path) as m, rasterio.open(cam_path) as c:
        mp = m.read().astype(np.float32).mean(axis=0)
        mvalid = m.read_masks(1) > 0
        cam = np.zeros((c.count, m.height, m.width), np.float32)
        for b in range(c.count):
            reproject(
                c.read(b + 1).astype(np.float32),
                cam[b],
                src_transform=c.transform,
                src_crs=c.crs,
                src_nodata=0,
                dst_transform=m.transform,
                dst_crs=m.crs,
                dst_nodata=0,
                resampling=Resampling.bilinear,
            )
        cvalid = np.all(cam > 0, axis=0)
        cp = cam.mean(axis=0)
        both = mvalid & cvalid
        g1, g2 = gradient(mp, both), gradient(cp, both)
        win = cv2.createHanningWindow((m.width, m.height), cv2.CV_32F)
        (dx, dy), resp = cv2.phaseCorrelate(g1.astype(np.float64), g2.astype(np.float64), win.astype(np.float64))
        east = dx * m.transform.a
        north = dy * m.transform.e  # transform.e < 0: +row is south
        if m.crs.is_geographic:  # degrees -> metres at the tile centre
            lat = np.radians(m.transform.f + m.transform.e * m.height / 2)
            east *= 111320.0 * np.cos(lat)
            north *= 110574.0
        return float(east), float(north), float(resp), float(both.mean())


def build(src_dirs: list[Path]) -> list[dict]:
    check_sources(src_dirs)
    rows = []
    for area in AREAS:
        with rasterio.open(locate(area.map_src.name, src_dirs)) as ds:
            bounds = area.bounds
            if area.key == "alaska":  # the overlap of the two footprints, in the map CRS
                with rasterio.open(locate(area.cameras[0][0].name, src_dirs)) as cds:
                    cb = transform_bounds(cds.crs, ds.crs, *cds.bounds, densify_pts=21)
                bounds = (
                    max(cb[0], ds.bounds.left),
                    max(cb[1], ds.bounds.bottom),
                    min(cb[2], ds.bounds.right),
                    min(cb[3], ds.bounds.top),
                )
            if bounds is None:
                window = Window(0, 0, ds.width, ds.height)
            else:
                window = from_bounds(*bounds, transform=ds.transform).round_offsets(op="ceil").round_lengths(op="floor")
                window = window.intersection(Window(0, 0, ds.width, ds.height))
            data, valid = read_window(ds, area.map_src, window)
            pixels, limits = stretch(data, valid)
            transform = ds.window_transform(window)
            map_path = HERE / area.map_out
            write(map_path, pixels, ds.crs, transform)
            map_bounds = rasterio.windows.bounds(window, ds.transform)
            map_crs = ds.crs
            rows.append(
                dict(
                    area=area.key,
                    role="map",
                    file=area.map_out,
                    source=area.map_src.name,
                    bands=area.map_src.bands,
                    crs=ds.crs,
                    res=(transform.a, -transform.e),
                    size=(pixels.shape[2], pixels.shape[1]),
                    limits=limits,
                    valid=float(valid.mean()),
                )
            )
        for cam_src, cam_out in area.cameras:
            with rasterio.open(locate(cam_src.name, src_dirs)) as cds:
                cb = transform_bounds(map_crs, cds.crs, *map_bounds, densify_pts=21)
                w = from_bounds(*cb, transform=cds.transform)
                w = Window(
                    int(np.floor(w.col_off)) - 1,
                    int(np.floor(w.row_off)) - 1,
                    int(np.ceil(w.width)) + 3,
                    int(np.ceil(w.height)) + 3,
                )
                w = w.intersection(Window(0, 0, cds.width, cds.height))
                data, valid = read_window(cds, cam_src, w)
                pixels, limits = stretch(data, valid)
                ctransform = cds.window_transform(w)
                cam_path = HERE / cam_out
                write(cam_path, pixels, cds.crs, ctransform)
                east, north, resp, ov = measure_offset(map_path, cam_path)
                row = dict(
                    area=area.key,
                    role="camera",
                    file=cam_out,
                    source=cam_src.name,
                    bands=cam_src.bands,
                    crs=cds.crs,
                    res=(ctransform.a, -ctransform.e),
                    size=(pixels.shape[2], pixels.shape[1]),
                    limits=limits,
                    valid=float(valid.mean()),
                    offset=(east, north, resp, ov),
                )
                print(
                    f"{area.key}: {cam_out}: camera offset vs map east {east:+.1f} m north {north:+.1f} m "
                    f"(phase-correlation response {resp:.3f}, common valid {ov:.2f})"
                )
                if area.correct:
                    # move the camera grid so its content lands on the map: shift by minus the offset
                    if cds.crs.is_projected:
                        fixed = Affine.translation(-east, -north) * ctransform
                    else:
                        raise RuntimeError("correction implemented for projected CRSs only")
                    write(cam_path, pixels, cds.crs, fixed)
                    e2, n2, r2, _ = measure_offset(map_path, cam_path)
                    row["corrected"] = (-east, -north)
                    row["after"] = (e2, n2, r2)
                    print(
                        f"  corrected geotransform by east {-east:+.1f} m north {-north:+.1f} m; "
                        f"re-measured east {e2:+.1f} m north {n2:+.1f} m (response {r2:.3f})"
                    )
                rows.append(row)
    for r in rows:
        p = HERE / r["file"]
        r["bytes"] = p.stat().st_size
        r["sha256"] = sha256(p)
    with open(HERE / "SHA256SUMS", "w") as f:
        for r in sorted(rows, key=lambda r: r["file"]):
            f.write(f"{r['sha256']}  {r['file']}\n")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("REAL_MAPS_SRC", os.pathsep.join(["/work/shared/data/real-maps", "/work/town_candidate"]))
    ap.add_argument(
        "--src",
        type=Path,
        action="append",
        help="source folder (repeatable; each file is taken from the first folder that holds it). "
        "Default: $REAL_MAPS_SRC (os.pathsep-separated) or /work/shared/data/real-maps and /work/town_candidate",
    )
    args = ap.parse_args()
    rows = build(args.src or [Path(d) for d in default.split(os.pathsep)])
    for r in rows:
        crs = r["crs"].to_epsg() or "WKT:" + r["crs"].to_wkt()[:40]
        print(
            f"{r['file']:40s} {r['role']:6s} EPSG:{crs} res {r['res'][0]:.6g}x{r['res'][1]:.6g} "
            f"{r['size'][0]}x{r['size'][1]} {r['bytes']} B valid {r['valid']:.3f} "
            f"stretch {[(round(a, 4), round(b, 4)) for a, b in r['limits']]} sha256 {r['sha256']}"
        )


if __name__ == "__main__":
    main()
