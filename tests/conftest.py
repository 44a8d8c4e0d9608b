"""Shared fixtures: small georeferenced rasters written by the tests themselves."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine

from harness import simd

REPO = Path(__file__).resolve().parent.parent

WriteTiff = Callable[..., Path]


def write_geotiff(path: Path, rgb: np.ndarray, crs: str, transform: Affine) -> Path:
    """Write an (H, W, 3) uint8 array as a GeoTIFF with the given CRS and GDAL (corner) transform."""
    h, w, _ = rgb.shape
    with rasterio.open(
        path, "w", driver="GTiff", width=w, height=h, count=3, dtype="uint8", crs=crs, transform=transform
    ) as dst:
        dst.write(np.moveaxis(rgb, -1, 0))
    return path


@pytest.fixture
def write_tiff() -> WriteTiff:
    return write_geotiff


def session_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The test session's cache folder, never the user's. Under pytest-xdist each worker has its own
    basetemp inside the session's folder, and the workers share one cache there: a tile, GHDL build,
    netlist or compiled kernel one worker made serves the other (every cache writes atomically, and a
    second process finishing the same item first is expected)."""
    base = tmp_path_factory.getbasetemp()
    return (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "cache"


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Generated tiles, builds and kernels go to the session's cache folder."""
    monkeypatch.setenv("HARNESS_CACHE_DIR", str(session_cache_dir(tmp_path_factory)))


# CI sets HARNESS_REQUIRE_HARDWARE=1 (.ci/run): a hardware test skipped for a missing tool (GHDL, Yosys,
# a netlist simulator) is then a failure, so CI can never go green without them. Users without the
# tools get the skips, each with its install command.
_HARDWARE_WORDS = ("ghdl", "yosys", "verilator", "iverilog")


def _hardware_skip(report: pytest.CollectReport | pytest.TestReport) -> str | None:
    if not (report.skipped and os.environ.get("HARNESS_REQUIRE_HARDWARE") == "1"):
        return None
    reason = str(report.longrepr[-1] if isinstance(report.longrepr, tuple) else report.longrepr)
    return reason if any(word in reason.lower() for word in _HARDWARE_WORDS) else None


def _fail(report: pytest.CollectReport | pytest.TestReport, reason: str) -> None:
    report.outcome = "failed"
    report.longrepr = f"hardware test skipped but HARNESS_REQUIRE_HARDWARE=1: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):  # type: ignore[no-untyped-def]
    outcome = yield
    report = outcome.get_result()
    reason = _hardware_skip(report)
    if reason is not None:
        _fail(report, reason)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: pytest.Collector):  # type: ignore[no-untyped-def]
    outcome = yield
    report = outcome.get_result()
    reason = _hardware_skip(report)
    if reason is not None:
        _fail(report, reason)


def pytest_terminal_summary(terminalreporter) -> None:  # type: ignore[no-untyped-def]
    """One line on the CPU and the kernels in use, at the end where a CI log's tail shows it: results
    that differ between two machines are read against it (harness/simd.py)."""
    import platform

    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    flags = simd._cpu_flags()
    numpy_top = [t for t in __cpu_dispatch__ if __cpu_features__.get(t)] or ["baseline"]
    terminalreporter.write_line(
        f"machine: {simd.cpu_model()} ({platform.machine()}), AVX-512 {'yes' if 'avx512f' in flags else 'no'}; "
        f"numpy's highest kernels {numpy_top[-1]}; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE')}"
    )
