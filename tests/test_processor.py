"""The processor model: the stages' arithmetic, the committed calibration, its measurement, the mission's use."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from harness.errors import HarnessError
from harness.hw.processor import (
    PYNQ_REMAP_FPS,
    STAGES,
    FrameWork,
    ProcessorModel,
    calibration_maps,
    load_processor,
    measure_processor,
    nominal_work,
)
from harness.mission import PipelineSpec, _with_processor, processor_model
from harness.scenario import load_scenario
from harness.vision.edges import make_detector

from .conftest import REPO

PER_UNIT = {"orthorectify": 2e-8, "gray": 3e-9, "otsu": 2e-9, "correlation": 5e-8}


def test_each_stage_costs_its_units_times_the_measured_cost_times_the_factor() -> None:
    model = ProcessorModel("A9", 100.0, PER_UNIT, "here", "source")
    work = FrameWork(template_px=70_000, dft_points=90_000)
    stages = model.stage_seconds(work)
    assert list(stages) == list(STAGES)
    assert stages["orthorectify"] == pytest.approx(100.0 * 2e-8 * 70_000)  # 0.14 s
    assert stages["otsu"] == pytest.approx(100.0 * 2e-9 * 70_000)
    assert stages["correlation"] == pytest.approx(100.0 * 5e-8 * 90_000)  # DFT points, not pixels
    assert model.frame_seconds(work) == pytest.approx(sum(stages.values()))
    assert "A9 625.0 ms" in model.describe(work) and "correlation 450.0" in model.describe(work)


def test_a_nominal_frame_is_its_footprint_on_the_grid_searched_at_the_floor() -> None:
    work = nominal_work((480.0, 360.0), 1.5, 3.0, 5.0)  # 320 x 240 grid pixels, a margin of 10
    assert work.template_px == 320 * 240
    assert work.dft_points == cv2.getOptimalDFTSize(260) * cv2.getOptimalDFTSize(340) == 270 * 360
    assert nominal_work((480.0, 360.0), 1.5, 3.0, 10.0).dft_points > work.dft_points  # a wider window


def test_the_committed_model_is_calibrated_on_the_pynq_remap() -> None:
    model = load_processor()
    data = json.loads((REPO / "harness" / "data" / "processor_a9.json").read_text())
    calibration = data["calibration"]
    assert calibration["processor_remap_s"] == pytest.approx(1.0 / PYNQ_REMAP_FPS) == pytest.approx(0.778, abs=1e-3)
    assert model.factor == pytest.approx(calibration["processor_remap_s"] / calibration["here_remap_s"])
    assert set(model.here_s_per_unit) == set(STAGES) and all(v > 0 for v in model.here_s_per_unit.values())
    assert "filter2d_and_remap.ipynb" in model.calibration and "9f86ff55" in model.calibration


def test_a_broken_model_file_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "processor.json"
    path.write_text('{"processor": "A9", "factor": 2.0}')
    with pytest.raises(HarnessError, match=r"processor\.json: not a processor model .*harness processor --write"):
        load_processor(path)


def test_the_calibration_map_is_the_notebooks_magnifier() -> None:
    map_x, map_y = calibration_maps()
    assert map_x.shape == map_y.shape == (1080, 1920)
    assert (map_x[540, 1210], map_y[540, 1210]) == (1205.0, 540.0)  # 10 px from the centre: 5 px in the source
    assert (map_x[540, 1300], map_y[100, 100]) == (1300.0, 100.0)  # outside the circle: the identity
    rows, cols = np.indices(map_x.shape, dtype=np.float32)
    moved = (map_x != cols) | (map_y != rows)
    inside = np.hypot(cols - 1200.0, rows - 540.0) < 60
    assert not moved[~inside].any() and int(moved.sum()) == int(inside.sum()) - 1  # all but the centre move


def test_measuring_times_every_stage_on_real_frames() -> None:
    data = measure_processor("default", frames=2)
    assert data["frames_timed"] == 2 and set(data["here_s_per_unit"]) == set(STAGES)
    assert all(0 < s < 1e-5 for s in data["here_s_per_unit"].values())  # seconds per pixel or DFT point
    calibration = data["calibration"]
    assert data["factor"] == pytest.approx(calibration["processor_remap_s"] / calibration["here_remap_s"])
    assert 0 < calibration["here_remap_s"] < 1.0


def test_only_the_rtl_pipelines_carry_the_processor_stages() -> None:
    default = load_scenario("default")
    assert processor_model(default) is None  # the scenario pages: the classifier alone
    a9 = default.with_overrides({"timing": {"processor": "cortex-a9"}})
    assert processor_model(a9) == load_processor()
    doubled = processor_model(a9.with_overrides({"timing": {"processor_factor": 2 * load_processor().factor}}))
    assert doubled is not None and doubled.factor == pytest.approx(2 * load_processor().factor)
    software = PipelineSpec("sobel/ncc", make_detector("sobel"), "ncc", 0.05, "software (fixed)")
    hardware = PipelineSpec("rtl-N9/ncc", SimpleNamespace(name="rtl-N9"), "ncc", 0.25, "RTL N9")  # type: ignore[arg-type]
    tile = SimpleNamespace(gsd_m=0.5)
    grid = SimpleNamespace(decimation=3)
    camera = SimpleNamespace(nadir_footprint_m=lambda h: (480.0, 360.0) if h == 400.0 else (math.nan, math.nan))
    poses = [SimpleNamespace(alt_m=a) for a in (390.0, 400.0, 410.0)]
    out = _with_processor(a9, [software, hardware], tile, grid, camera, poses)  # type: ignore[arg-type]
    work = nominal_work((480.0, 360.0), 1.5, 3.0, 5.0)
    assert out[0] == software
    assert out[1].latency_s == 0.25 and out[1].processor == load_processor()  # each frame adds its own
    assert out[1].timing.startswith("RTL N9 + Cortex-A9") and out[1].timing.endswith("each frame its own work")
    assert f"{1e3 * load_processor().frame_seconds(work):.1f} ms" in out[1].timing  # the nominal frame's
    assert _with_processor(default, [software, hardware], tile, grid, camera, poses) == [software, hardware]  # type: ignore[arg-type]
