"""The processor stages of a frame on the ZYNQ's ARM: orthorectification, gray, Otsu and correlation.

On the paper's board (ZC702 / Zedboard: XC7Z020, two Cortex-A9 cores at 667 MHz) only the 3x3
classifier runs in the fabric; the processor warps the frame onto the map grid, converts it to gray,
finds its Otsu level and correlates the classified edges with the map. No per-stage Cortex-A9
figures were found for these operations, so the model is **measured software time scaled by a
stated factor**:

- each stage's cost is measured on the machine that wrote :data:`PROCESSOR_DATA`, with the harness's
  own functions on a scenario's real frames, per unit of work (template pixels; for the correlation,
  points of the DFTs it computes), one thread;
- the factor is calibrated on the one software figure for the Z-7020's Cortex-A9 with a public
  source: Xilinx's PYNQ-Z1 notebook ``filter2d_and_remap.ipynb`` (repository
  Xilinx/PYNQ-ComputerVision, commit 9f86ff55, ``boards/Pynq-Z1/notebooks``) ran OpenCV's software
  ``cv2.remap`` (bilinear, 8-bit gray 1920 x 1080, an identity map with a 2x magnifier of radius 60 px
  at (1200, 540)) at **1.2854 frames/s** on the board's Cortex-A9 at 650 MHz. Its loop also reads and
  writes the HDMI frames (uncached buffers), so the factor is an upper bound on the slowdown. The
  same remap is timed here, and ``factor = 1 / 1.2854 s / t_here``.

The committed figures make every run deterministic; ``harness processor`` measures them again on
the machine at hand and prints them beside the committed ones (``--write`` replaces them).
"""

from __future__ import annotations

import json
import math
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import date
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from harness.errors import HarnessError
from harness.resources import packaged_dir
from harness.simd import cpu_model
from harness.vision.matching import correlation_dft_shape

__all__ = [
    "PROCESSOR_DATA",
    "PYNQ_REMAP_FPS",
    "STAGES",
    "FrameWork",
    "ProcessorModel",
    "load_processor",
    "nominal_work",
    "calibration_maps",
    "calibration_remap_s",
    "measure_processor",
]

PROCESSOR_DATA = packaged_dir("data") / "processor_a9.json"
PYNQ_REMAP_FPS = 1.285420382805219  # the notebook's printed software-remap rate on the PYNQ-Z1, frames/s
_PYNQ_SOURCE = (
    "Xilinx/PYNQ-ComputerVision @ 9f86ff55ce2552339e6a725778dc109bc9248ddc, "
    "boards/Pynq-Z1/notebooks/filter2d_and_remap.ipynb, 'Run SW remap': cv2.remap INTER_LINEAR on 8-bit "
    "1920 x 1080 HDMI frames, 12 frames, Cortex-A9 at 650 MHz; HDMI frame reads and writes included"
)
_REMAP_SIZE = (1920, 1080)  # width, height of the notebook's frames
_REMAP_LENS = (1200, 540, 60, 2.0)  # its magnifier: centre col, row, radius px, zoom
_REMAP_REPEATS = 12  # the notebook's frame count

STAGES = ("orthorectify", "gray", "otsu", "correlation")


@dataclass(frozen=True)
class FrameWork:
    """The work of one frame's processor stages: ``template_px`` pixels of the frame warped onto the map
    grid (orthorectified, converted to gray, binarised), and ``dft_points`` points of each DFT the
    correlation computes (the padded search window's rows x columns)."""

    template_px: int
    dft_points: int

    def units(self, stage: str) -> int:
        """The units ``stage``'s cost is counted in: DFT points for the correlation, else template pixels."""
        return self.dft_points if stage == "correlation" else self.template_px


@dataclass(frozen=True)
class ProcessorModel:
    """The processor's seconds per unit of work per stage: ``here_s_per_unit`` measured on the
    reference machine, times ``factor`` (processor seconds per reference-machine second)."""

    name: str
    factor: float
    here_s_per_unit: dict[str, float]
    measured_on: str
    calibration: str

    def stage_seconds(self, work: FrameWork) -> dict[str, float]:
        """Seconds of each stage of a frame with ``work`` on the processor."""
        return {stage: self.factor * self.here_s_per_unit[stage] * work.units(stage) for stage in STAGES}

    def frame_seconds(self, work: FrameWork) -> float:
        """Seconds of all the processor stages of a frame with ``work``."""
        return sum(self.stage_seconds(work).values())

    def describe(self, work: FrameWork) -> str:
        """The stages' milliseconds for ``work``, in words, for a timing-model note."""
        parts = ", ".join(f"{stage} {1e3 * s:.1f}" for stage, s in self.stage_seconds(work).items())
        return f"{self.name} {1e3 * self.frame_seconds(work):.1f} ms ({parts}; x{self.factor:.1f} of the measured)"


def load_processor(path: Path = PROCESSOR_DATA) -> ProcessorModel:
    """The processor model committed in ``path`` (written by :func:`measure_processor`)."""
    try:
        data = json.loads(path.read_text())
        return ProcessorModel(
            data["processor"],
            float(data["factor"]),
            {stage: float(data["here_s_per_unit"][stage]) for stage in STAGES},
            str(data["measured_on"]),
            str(data["calibration"]["source"]),
        )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise HarnessError(
            f"{path}: not a processor model ({exc}); rewrite it with 'harness processor --write'"
        ) from None


def nominal_work(
    camera_footprint_m: tuple[float, float], grid_gsd_m: float, n_sigma: float, min_sigma_m: float
) -> FrameWork:
    """A nadir frame's work on a matching grid of ``grid_gsd_m`` (m per grid pixel): its footprint
    (``camera_footprint_m``: width, height in m) in grid pixels, and the DFTs of the smallest search
    window the matcher uses (a margin of ``n_sigma`` x ``min_sigma_m`` around it, OpenCV's optimal DFT
    sizes). Wider windows, when the prediction is less certain, cost more than this."""
    cols = math.ceil(camera_footprint_m[0] / grid_gsd_m)
    rows = math.ceil(camera_footprint_m[1] / grid_gsd_m)
    margin = math.ceil(n_sigma * min_sigma_m / grid_gsd_m)
    return FrameWork(rows * cols, math.prod(correlation_dft_shape((rows + 2 * margin, cols + 2 * margin))))


def calibration_maps() -> tuple[np.ndarray, np.ndarray]:
    """The calibration remap's source columns and rows (float32 (1080, 1920)) for each output pixel: the
    identity, but inside a circle of radius 60 px at (1200, 540), which shows its centre zoomed 2x."""
    width, height = _REMAP_SIZE
    cx, cy, radius, zoom = _REMAP_LENS
    rows, cols = np.indices((height, width), dtype=np.float32)
    dx, dy = cols - cx, rows - cy
    inside = np.hypot(dx, dy) < radius
    return np.where(inside, cx + dx / zoom, cols).astype(np.float32), np.where(inside, cy + dy / zoom, rows).astype(
        np.float32
    )


def calibration_remap_s(repeats: int = _REMAP_REPEATS) -> float:
    """Median seconds of the calibration remap here (the PYNQ notebook's: bilinear, 8-bit gray
    1920 x 1080, identity map with a 2x magnifier), on one OpenCV thread."""
    map_x, map_y = calibration_maps()
    image = np.random.default_rng(0).integers(0, 256, map_x.shape, dtype=np.uint8)
    out = np.empty_like(image)
    return _median_s(lambda: cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, dst=out), repeats)


def _median_s(call: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def measure_processor(
    scenario_path: str | Path, frames: int = 60, progress: Callable[[str, float, float], None] | None = None
) -> dict[str, Any]:
    """Measure the stages' seconds per unit here on the first ``frames`` valid frames of the scenario
    (flown and rendered; the svr-fixed detector, which binarises as the rtl-* pipelines do; the true
    pose, the search window at the prediction's floor), and the calibration remap; returns the data
    :func:`load_processor` reads. One OpenCV and BLAS thread throughout; ``progress(stage, done, total)``."""
    from harness.mission import StageClock, fly_and_render, matching_grid, single_threaded_numerics
    from harness.scenario import load_scenario
    from harness.vision.avl import AvlConfig, AvlPipeline, orthorectify
    from harness.vision.edges import make_detector
    from harness.vision.preprocess import to_gray

    scenario = load_scenario(scenario_path)
    config = AvlConfig(tilt_sigma_rad=0.0, map_sigma_m=0.0)
    per_unit: dict[str, list[float]] = {stage: [] for stage in STAGES}
    with single_threaded_numerics(), fly_and_render(scenario, StageClock(), progress) as sortie:
        grid = matching_grid(sortie)
        detector = make_detector("svr-fixed")
        avl = AvlPipeline(detector, grid.segment(detector), sortie.tiles.reference, sortie.enu, sortie.camera, config)
        chosen = [f for f in sortie.frames if f.valid and f.image is not None][:frames]
        for k, frame in enumerate(chosen):
            assert frame.image is not None  # chosen for it
            fix = avl.process(frame, frame.pose, config.min_sigma_m)
            rectified = orthorectify(frame.image, sortie.camera, frame.pose, avl.tile, avl.enu, grid.decimation)
            if fix.dft_points == 0 or "correlate" not in fix.stage_s or rectified is None:
                continue
            gray, seen = to_gray(rectified[0]), rectified[1]
            otsu_s = _median_s(partial(_binarise, gray, seen), 3)
            per_unit["orthorectify"].append(fix.stage_s["orthorectify"] / fix.template_px)
            per_unit["gray"].append(fix.stage_s["gray"] / fix.template_px)
            per_unit["otsu"].append(otsu_s / fix.template_px)
            per_unit["correlation"].append(fix.stage_s["correlate"] / fix.dft_points)
            if progress is not None:
                progress("frames timed", k + 1, len(chosen))
        if not per_unit["correlation"]:
            raise HarnessError(f"{scenario_path}: no frame gave a correlation to time")
        remap_s = calibration_remap_s()
    a9_remap_s = 1.0 / PYNQ_REMAP_FPS
    return {
        "processor": "Cortex-A9 (ZYNQ-7020 PS, 650 MHz)",
        "factor": a9_remap_s / remap_s,
        "here_s_per_unit": {stage: statistics.median(v) for stage, v in per_unit.items()},
        "units": {"correlation": "DFT point", **{s: "template pixel" for s in STAGES if s != "correlation"}},
        "frames_timed": len(per_unit["correlation"]),
        "measured_on": f"{platform.machine()} ({cpu_model()}), OpenCV {cv2.__version__}, "
        f"{date.today().isoformat()}, scenario {scenario.name}",
        "calibration": {
            "source": _PYNQ_SOURCE,
            "processor_remap_s": a9_remap_s,
            "here_remap_s": remap_s,
        },
    }


def _binarise(gray: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """What the processor does for the rtl-* cores after gray: the Otsu level of the frame's valid pixels
    less their rim, and the binary image above it."""
    from harness.vision.edges.base import inner_mask
    from harness.vision.preprocess import otsu_threshold

    return np.asarray(gray > otsu_threshold(gray, inner_mask(seen)))
