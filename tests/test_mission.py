"""`harness run` end to end on a short scenario: results folder, determinism, failure leaves nothing."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.errors import OutputError, ScenarioError
from harness.eval.report import navigation_table, run_errors
from harness.io.run_folder import write_run
from harness.mission import run_mission, single_threaded_numerics
from harness.navigation import BusyCore, core_schedule
from harness.resources import MAPS_DIR
from harness.scenario import load_scenario
from harness.vision.svr import DEFAULT_MODEL_PATH, load_model

from .conftest import REPO

SHORT = """
name = "short"
seed = {seed}
[map]
size_px = [2048, 2048]
[flight]
speed_mps = 45.0
waypoints_deg = [[-23.2022, -45.9000, 300.0], [-23.1978, -45.9000, 300.0]]
[camera]
rate_hz = 2.0
[pipelines]
compare = ["svr-float", "canny/ccorr"]
"""
NO_FILES = "[output]\nrerun = false\nplots = false\n"
"""Appended to SHORT by tests that read only the tables: no Rerun recording, no plots (about 6 s a run)."""


def _scenario(tmp_path: Path, seed: int = 3, text: str = SHORT) -> Path:
    path = tmp_path / f"short-{seed}.toml"
    path.write_text(text.format(seed=seed))
    return path


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory):
    folder = tmp_path_factory.mktemp("mission")
    scenario = load_scenario(_scenario(folder))
    return folder, scenario, run_mission(scenario)


def test_run_writes_a_complete_folder(first_run) -> None:
    folder, scenario, result = first_run
    out = write_run(result, folder / "runs", repo=REPO)
    assert out.name == f"short-{scenario.content_hash()}"
    for name in (
        "table.md",
        "table.csv",
        "compute.csv",
        "summary.csv",
        "legs.csv",
        "frames.csv",
        "truth.npz",
        "manifest.json",
        "telemetry.tlog",
    ):
        assert (out / name).is_file(), name
    assert (out / "plots" / "track.png").stat().st_size > 10_000
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["scenario"]["hash"] == scenario.content_hash() and manifest["scenario"]["seed"] == 3
    assert manifest["environment"]["versions"]["jsbsim"] and "flight" in manifest["wall_time_s"]
    assert "svr-float/ncc" in (out / "table.md").read_text() and "INS + GNSS" in (out / "table.csv").read_text()
    for plot in ("track", "error_vs_time", "error_cdf", "gnss"):
        assert (out / "plots" / f"{plot}.png").stat().st_size > 10_000, plot
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]
    _check_tidy_files(out, result)
    _check_telemetry(out / "telemetry.tlog", result)
    # a second write numbers a new folder; --overwrite replaces; never silently
    again = write_run(result, folder / "runs", repo=REPO)
    assert again.name.endswith("-2")
    assert write_run(result, folder / "runs", repo=REPO, overwrite=True) == out


def _check_telemetry(path: Path, result) -> None:
    """The run folder's tlog holds every run as its own system, its last position that of the run."""
    from pymavlink import mavutil

    from harness.io.mavlink_out import telemetry_systems

    log, last = mavutil.mavlink_connection(str(path)), {}
    while (m := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        last[m.get_srcSystem()] = m
    log.close()
    systems, runs = telemetry_systems(result), {r.name: r.solution for r in result.runs}
    assert set(last) == set(systems)
    for sysid, name in systems.items():
        track = result.flight.trajectory if name == "truth" else runs[name]
        expected = np.degrees(np.interp(last[sysid].time_boot_ms * 1e-3, track.t_s, track.lat_rad))
        assert last[sysid].lat * 1e-7 == pytest.approx(expected, abs=1e-6), name


def _check_tidy_files(out: Path, result) -> None:
    """The per-sample Parquet files and the numeric table.csv agree with the display table."""
    import pandas as pd

    table = pd.read_csv(out / "table.csv", index_col="run")
    assert table["rms_m"].dtype == np.float64 and np.isnan(table.loc["INS only", "fix_latency_s"])
    shown = navigation_table(run_errors(result))
    printed = {row[0]: row[shown.columns.index("RMS (m)")] for row in shown.rows}
    assert all(f"{table.loc[run, 'rms_m']:.2f}" == printed[run] for run in printed)
    ts = pd.read_parquet(out / "timeseries.parquet")
    assert set(ts["run"]) == set(printed)
    one = ts[ts["run"] == "INS + GNSS"]
    assert np.sqrt(np.mean(one["error_horizontal_m"] ** 2)) == pytest.approx(table.loc["INS + GNSS", "rms_m"])
    # NED offsets on the ellipsoid vs distances in the ENU plane of the tile centre: differ by
    # (distance from the centre / Earth radius) x error, under 1e-3 x 100 m here
    np.testing.assert_allclose(np.hypot(one["error_north_m"], one["error_east_m"]), one["error_horizontal_m"], atol=0.1)
    assert (ts["sigma_north_m"] > 0).all() and (ts["nees_position"] >= 0).all()
    fixes = pd.read_parquet(out / "fixes.parquet")
    svr = fixes[fixes["run"] == "svr-float/ncc"]
    assert int(svr["used"].sum()) == int(table.loc["svr-float/ncc", "used"]) and svr["cov_ee_m2"].gt(0).any()
    updates = pd.read_parquet(out / "updates.parquet")
    assert {"gnss", "vision"} <= set(updates["kind"]) and updates["nis"].notna().any()
    gnss = pd.read_parquet(out / "gnss.parquet")
    assert len(gnss) == len(result.sensors.gnss) and gnss["n_tracked"].max() >= 4


def test_every_frame_went_through_every_pipeline(first_run) -> None:
    _, _, result = first_run
    assert [r.name for r in result.runs] == ["INS only", "INS + GNSS", "svr-float/ncc", "canny/ccorr"]
    errors = {e.run.name: e for e in run_errors(result)}
    for run in result.vision_runs:
        assert len(run.fixes) == len(result.frames) > 10
        accepted = np.array([f.accepted for f in run.fixes])
        # this small tile is mostly pasture and lake: many frames are featureless or weak (canny/ccorr
        # accepts 4 of 22), but every pipeline must produce some fixes, and those must be right
        assert accepted.sum() >= 3
        assert np.all(errors[run.name].fix_error_m[accepted] < 10.0)
    # with GNSS all along, every aided run stays within a few metres; INS alone does not
    assert np.sqrt(np.mean(errors["INS + GNSS"].error_m ** 2)) < 5.0
    assert np.sqrt(np.mean(errors["svr-float/ncc"].error_m ** 2)) < 5.0


def test_same_seed_same_table_and_new_seed_new_noise_same_flight(first_run, tmp_path: Path) -> None:
    """The twin renders its camera scenes and runs its navigation runs on two forked workers: the same
    frames and numbers, bit for bit."""
    folder, scenario, result = first_run
    twin = run_mission(load_scenario(_scenario(tmp_path, 3)), workers=2)

    assert navigation_table(run_errors(twin)) == navigation_table(run_errors(result))
    assert [r.name for r in twin.runs] == [r.name for r in result.runs]
    for a, b in zip(result.runs, twin.runs, strict=True):
        assert np.array_equal(a.solution.lat_rad, b.solution.lat_rad) and np.array_equal(a.solution.cov, b.solution.cov)
        assert [d.reason for d in a.decisions] == [d.reason for d in b.decisions]
    assert all(np.array_equal(a.image, b.image) for a, b in zip(result.frames, twin.frames, strict=True))
    other = run_mission(load_scenario(_scenario(tmp_path, 4)))
    assert np.array_equal(other.flight.trajectory.lat_rad, result.flight.trajectory.lat_rad)
    assert not np.array_equal(other.frames[0].image, result.frames[0].image)


def test_failed_run_leaves_no_folder(tmp_path: Path) -> None:
    bad = SHORT.replace('[[-23.2022, -45.9000, 300.0], [-23.1978, -45.9000, 300.0]]',
                        '[[-23.2022, -45.9000, 300.0], [-23.1700, -45.9000, 300.0]]')  # fmt: skip
    scenario = load_scenario(_scenario(tmp_path, 3, bad))
    with pytest.raises(ScenarioError, match=r"waypoints_deg\[1\] = \(-23.17000, -45.90000\) is outside the imagery"):
        run_mission(scenario)  # checked before the flight, with the bounds it must stay in
    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", "run", str(tmp_path / "short-3.toml"), "--results", str(tmp_path / "r")],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert re.search(r"must lie in lat -23\.\d+\.\.-23\.\d+, lon -45\.\d+\.\.-45\.\d+ deg", proc.stderr)
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_staged_folder_is_removed_when_writing_fails(first_run, tmp_path: Path, monkeypatch) -> None:
    _, _, result = first_run
    import harness.eval.plots as plots  # write_run imports the plotting functions when it plots

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(plots, "plot_track", broken)
    with pytest.raises(OSError):
        write_run(result, tmp_path / "runs", repo=REPO)
    assert not any((tmp_path / "runs").iterdir())


def test_existing_folder_is_not_overwritten_silently(tmp_path: Path) -> None:
    from harness.io.results import staged_dir

    target = tmp_path / "run"
    target.mkdir()
    with pytest.raises(OutputError, match="already exists"), staged_dir(target):
        pass


def test_list_shows_scenarios_aircraft_and_detectors() -> None:
    proc = subprocess.run([sys.executable, "-m", "harness.cli", "list"], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    for shown in ("cross-date-idaho", "c172x", "svr-fixed", "rtl-N9", "tactical", "N#9"):
        assert shown in proc.stdout, shown


def test_rerun_recording_verifies_and_holds_the_entities(first_run, tmp_path: Path) -> None:
    _, _, result = first_run
    out = write_run(result, tmp_path / "runs", repo=REPO)
    rrd = out / "run.rrd"
    rerun = Path(sys.executable).parent / "rerun"
    verify = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    stats = subprocess.run([str(rerun), "rrd", "stats", str(rrd)], capture_output=True, text=True, timeout=120)
    for entity in (
        "/world/map",
        "/world/truth",
        "/world/camera/footprint",
        "/camera/image",
        "/world/svr-float-ncc/fixes",
        "/vision/svr-float-ncc/edges",
        "/vision/canny-ccorr/surface",
        "/errors/canny-ccorr/fix_m",
        "/world/INSonly/estimate",
        "/errors/INS-GNSS/horizontal_m",
        "/world/gnss/fix",
        "/gnss/tracked",
    ):
        assert entity in stats.stdout, entity


ALASKA_SHORT = f"""
name = "alaska-short"
seed = 2
[map]
source = "file"
path = "{MAPS_DIR}/alaska_s2_20231009_map.tif"
camera_imagery = "file"
camera_path = "{MAPS_DIR}/alaska_l9_20230630_camera.tif"
registration_sigma_m = 8.0
[flight]
speed_mps = 35.0
waypoints_deg = [[63.8750, -160.8040, 1200.0], [63.8845, -160.8040, 1200.0]]
[camera]
size_px = [160, 120]
rate_hz = 2.0
"""


def test_accuracy_runs_on_a_file_map_with_camera_imagery_of_another_date(tmp_path: Path) -> None:
    """`harness accuracy` on a real cross-date file map: the easy 'same' case and the camera's own file,
    labelled, with the calibration and wrong-fix columns, written to the file asked for."""
    scenario = tmp_path / "alaska-short.toml"
    scenario.write_text(ALASKA_SHORT)
    out = tmp_path / "accuracy.md"
    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", "accuracy", str(scenario), "--out", str(out), "--detector", "canny"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    text = out.read_text()
    assert "inside own 95 % ellipse (%)" in text and "accepted >3 px off (%)" in text
    rows = [line for line in text.splitlines() if line.startswith("| alaska-short")]
    # two imageries x level/banked x two matchers, canny only
    assert len(rows) == 8
    assert sum("(easy case" in r for r in rows) == 4
    assert sum("alaska_l9_20230630_camera.tif" in r for r in rows) == 4
    assert all("| canny/" in r for r in rows)


def test_integrity_columns_and_fix_decisions_agree_with_the_filter_log(first_run) -> None:
    """HPL and misleading rate recomputed from the solution's covariance; every frame has one decision;
    'used' is exactly the set of vision updates the filter applied; the outcome table adds up."""
    from harness.eval.report import fix_outcome_table
    from harness.vision.integrity import HPL_99_FACTOR

    _, _, result = first_run
    errors = run_errors(result)
    for e in errors:
        cov = e.run.solution.pos_cov[:, 0:2, 0:2]
        hpl = HPL_99_FACTOR * np.sqrt(np.linalg.eigvalsh(cov)[:, -1])
        assert np.allclose(e.hpl_m, hpl)
        assert np.array_equal(e.misleading, e.error_m > hpl)
    table = navigation_table(errors)
    assert "HPL99 median (m)" in table.columns and "misleading (% of time)" in table.columns
    outcomes = fix_outcome_table(errors)
    for e in errors[2:]:
        assert len(e.run.decisions) == len(e.run.fixes) == len(result.frames)
        applied = {int(r.extra["frame"]) for r in e.run.solution.updates if r.kind == "vision" and r.accepted}
        assert {d.index for d in e.run.decisions if d.used} == applied
        counted = sum(int(row[3]) for row in outcomes.rows if row[0] == e.run.name)
        assert counted == len(result.frames)
        for d, fix in zip(e.run.decisions, e.run.fixes, strict=True):
            if not fix.accepted:
                assert not d.used and d.stage in ("frame", "matcher") and d.reason == fix.reason


def test_run_uses_the_model_given_with_model(tmp_path: Path) -> None:
    """`harness run --model PATH` (what `harness train --model PATH` writes) replaces the shipped model."""
    shipped = json.loads(DEFAULT_MODEL_PATH.read_text())
    other = dict(shipped, bias=shipped["bias"] + 0.3, intercept=shipped["intercept"] + 0.3)  # more windows are edges
    (tmp_path / "other.json").write_text(json.dumps(other))
    scenario = _scenario(
        tmp_path, 3, SHORT.replace('compare = ["svr-float", "canny/ccorr"]', 'compare = ["svr-float"]') + NO_FILES
    )
    tables = []
    for extra in ([], ["--model", str(tmp_path / "other.json")]):
        out = tmp_path / f"r{len(tables)}"
        proc = subprocess.run(
            [sys.executable, "-m", "harness", "run", str(scenario), "--quiet", "--results", str(out), *extra],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 0, proc.stderr
        (folder,) = out.iterdir()
        tables.append((folder / "table.md").read_text())
    assert f"SVR model `{load_model().model_hash()}`" in tables[0]
    other_hash = load_model(tmp_path / "other.json").model_hash()
    assert other_hash != load_model().model_hash() and f"SVR model `{other_hash}`" in tables[1]
    svr_rows = [next(line for line in t.splitlines() if line.startswith("| svr-float")) for t in tables]
    assert svr_rows[0] != svr_rows[1]
    missing = subprocess.run(
        [sys.executable, "-m", "harness", "run", str(scenario), "--model", str(tmp_path / "nope.json")],
        capture_output=True,
        text=True,
    )
    assert missing.returncode == 2 and "pipelines.svr_model: file not found" in missing.stderr


def test_plot_format_writes_every_plot_in_each_format(tmp_path: Path) -> None:
    scenario = _scenario(tmp_path, 3)
    bad = subprocess.run(
        [sys.executable, "-m", "harness", "run", str(scenario), "--plot-format", "png,gif"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "png, svg, pdf" in bad.stderr and "Traceback" not in bad.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "harness", "run", str(scenario), "-q", "--results", str(tmp_path / "r")]
        + ["--plot-format", "svg,pdf"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    (folder,) = (tmp_path / "r").iterdir()
    names = sorted(p.name for p in (folder / "plots").iterdir())
    stems = ("error_cdf", "error_vs_time", "gnss", "stanford", "track")
    assert names == sorted(f"{s}.{ext}" for s in stems for ext in ("pdf", "svg"))
    assert (folder / "plots" / "track.pdf").read_bytes().startswith(b"%PDF")


def test_one_core_drops_or_queues_the_frames_it_cannot_take() -> None:
    """A 1.2 s pipeline under a 2 Hz camera: "drop" takes the frames at 0, 1.5, 3.0 s (every third);
    "queue" takes every frame, frame k's fix arriving at 1.2 (k + 1) s; "unlimited" at t + 1.2 s."""
    t = np.arange(7) * 0.5
    drop = core_schedule(t, 1.2, "drop")
    assert np.array_equal(np.isnan(drop), [False, True, True, False, True, True, False])
    assert np.allclose(drop[[0, 3, 6]], t[[0, 3, 6]] + 1.2)
    assert np.allclose(core_schedule(t, 1.2, "queue"), 1.2 * (np.arange(7) + 1))
    assert np.allclose(core_schedule(t, 1.2, "unlimited"), t + 1.2)
    assert np.allclose(core_schedule(t, 0.4, "drop"), t + 0.4)  # a core faster than the camera drops nothing
    with pytest.raises(ValueError, match="unknown busy-core policy"):
        core_schedule(t, 1.2, "juggle")


def test_a_frames_own_processor_seconds_keep_the_core_busy() -> None:
    """A 0.2 s classifier, then each frame's processor seconds: frame 0's 0.6 s (a wide search) keeps the
    core busy to 0.8 s, so the frame at 0.5 s is dropped; the one at 1.0 s starts at once."""
    core = BusyCore(0.2, "drop")
    start = core.start(0, 0.0)
    assert start == 0.0 and core.finish(0, start, 0.6) == pytest.approx(0.8)
    assert core.start(1, 0.5) is None and core.free_s == pytest.approx(0.8)
    assert core.start(2, 1.0) == 1.0 and core.finish(2, 1.0) == pytest.approx(1.2)  # no processor: the classifier
    queue = BusyCore(0.2, "queue")
    queue.finish(0, 0.0, 0.6)
    assert queue.start(1, 0.5) == pytest.approx(0.8)  # waits for the core


def test_a_busy_core_drops_frames_in_a_run_and_the_used_fixes_are_as_old_as_the_latency(tmp_path: Path) -> None:
    text = SHORT.replace('compare = ["svr-float", "canny/ccorr"]', 'compare = ["canny/ccorr"]').format(seed=3)
    path = tmp_path / "busy.toml"
    path.write_text(text + '[timing]\nsoftware_latency_s = 1.2\nbusy_core = "drop"\n')
    (run,) = run_mission(load_scenario(path)).vision_runs
    t0 = run.fixes[0].t_capture_s
    busy = [d.index for d in run.decisions if d.reason.startswith("core busy")]
    assert len(run.decisions) > 15
    assert busy == [f.index for f in run.fixes if round((f.t_capture_s - t0) / 0.5) % 3]
    ages = [u.t_arrival_s - u.t_capture_s for u in run.solution.updates if u.kind == "vision"]
    assert ages and all(a == pytest.approx(1.2) for a in ages)


def test_opencv_and_blas_run_on_one_thread_during_a_mission_and_get_their_pools_back_after() -> None:
    """Neither OpenCV's nor OpenBLAS's parallel code paths are thread-count invariant, so a mission pins
    both pools to one thread (cross-date-idaho seed 5's Sobel row moved by 1.6 m with the BLAS's)."""
    import cv2
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas_threads() -> set[int]:
        return {pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"}

    assert blas_threads(), "numpy's BLAS is not visible to threadpoolctl"
    before = cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        with threadpool_limits(limits=2, user_api="blas"):
            with single_threaded_numerics():
                assert cv2.getNumThreads() == 1
                assert blas_threads() == {1}
            assert cv2.getNumThreads() == 2
            assert blas_threads() == {2}
            with pytest.raises(RuntimeError), single_threaded_numerics():
                raise RuntimeError("a failing run")
            assert cv2.getNumThreads() == 2
            assert blas_threads() == {2}
    finally:
        cv2.setNumThreads(before)
