"""`harness sweep`: validation before any work, Dask runs surviving a SIGKILLed worker, resuming an
interrupted sweep, and tables identical whatever the number of workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.sweep import SweepError, load_sweep
from harness.sweep.runner import DONE_MARKER
from harness.sweep.stats import MIN_VERDICT_SEEDS, RESAMPLES, bootstrap, outage_ends, paired_differences
from tests.conftest import session_cache_dir

SHORT = """
name = "short"
seed = 1
[map]
size_px = [2048, 2048]
[flight]
speed_mps = 45.0
waypoints_deg = [[-23.2022, -45.9000, 300.0], [-23.1985, -45.9000, 300.0]]
[camera]
size_px = [160, 120]
rate_hz = 1.0
[gnss]
outages = [{ start_s = 3.0, end_s = 7.0 }]
[pipelines]
compare = ["svr-float", "canny/ccorr"]
[output]
rerun = false
plots = false
"""

SWEEP = """
name = "tiny"
description = "two seeds x two outage ends"
base = "short.toml"
seeds = [3, 4]
[grid]
"gnss.outages.0.end_s" = [6.0, 8.0]
"""
RUNS = 4
_TIMEOUT_S = 150


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sweep")
    (root / "short.toml").write_text(SHORT)
    (root / "tiny.toml").write_text(SWEEP)
    return root


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The environment of every process started here: the session's tile cache, no outside scheduler."""
    out = {k: v for k, v in os.environ.items() if k != "DASK_SCHEDULER_ADDRESS"}
    out["HARNESS_CACHE_DIR"] = str(session_cache_dir(tmp_path_factory))
    return out


def _sweep(folder: Path, env: dict[str, str], out: str, *extra: str) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "harness", "sweep", str(folder / "tiny.toml"), "--out", str(folder / out)]
    return subprocess.Popen(
        [*command, "--quiet", *extra],
        env=env,
        cwd=folder,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: the local cluster's workers end with it
    )


def _finish(proc: subprocess.Popen[str]) -> tuple[int, str, str]:
    stdout, stderr = proc.communicate(timeout=_TIMEOUT_S)
    return proc.returncode, stdout, stderr


def _end(procs: list[subprocess.Popen[str]]) -> None:
    """Kill every process started by a test (and the group of each, for the local cluster's workers)."""
    for proc in procs:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:  # not a group leader (the cluster's processes)
                proc.kill()
        proc.wait(timeout=30)


def _wait_for(condition: Callable[[], object], what: str, timeout_s: float = _TIMEOUT_S) -> object:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = condition()
        if found:
            return found
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def reference(folder: Path, env: dict[str, str]) -> Path:
    """The sweep on a local cluster of one worker process."""
    procs = [_sweep(folder, env, "one", "--workers", "1")]
    try:
        code, stdout, stderr = _finish(procs[0])
    finally:
        _end(procs)
    assert code == 0, stderr
    return folder / "one"


def _same_result(out: Path, reference: Path) -> None:
    page = (out / "sweep.md").read_text()
    assert page == (reference / "sweep.md").read_text()
    assert page.count("Error at the end of the outage, against INS + GNSS") == 2  # one per cell
    pd.testing.assert_frame_equal(pd.read_parquet(out / "sweep.parquet"), pd.read_parquet(reference / "sweep.parquet"))
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert len(runs) == RUNS and all(not name.startswith(".") for name in runs), runs  # no duplicate, no staging
    assert all((out / "runs" / name / DONE_MARKER).is_file() for name in runs)
    assert json.loads((out / "failures.json").read_text()) == []


# --- the sweep file, validated before any work --------------------------------------------------


def _write(folder: Path, text: str, name: str = "bad.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_grid_expands_in_order_with_list_indices(folder: Path) -> None:
    spec = load_sweep(folder / "tiny.toml")
    assert [(r.cell, r.seed) for r in spec.runs] == [(0, 3), (0, 4), (1, 3), (1, 4)]
    assert [r.scenario.gnss.outages[0].end_s for r in spec.runs] == [6.0, 6.0, 8.0, 8.0]
    assert all(r.scenario.gnss.outages[0].start_s == 3.0 for r in spec.runs)
    assert len({r.stem for r in spec.runs}) == RUNS
    counted = load_sweep(_write(folder, 'base = "short.toml"\nseeds = { start = 5, count = 3 }\n', "counted.toml"))
    assert counted.seeds == (5, 6, 7) and counted.axes == () and counted.name == "counted"


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('base = "short.toml"\nseeds = [1]\nrepeats = 3\n', ["unknown key(s) repeats", "allowed keys: name"]),
        ('base = "short.toml"\nseeds = [1]\n[grid]\n"imu.grade" = ["consumer", "bogus"]\n', ["'imu.grade'", "'bogus'"]),
        ('base = "short.toml"\nseeds = [1]\n[grid]\n"gnss.nope" = [1]\n', ["'gnss.nope'", "unknown key"]),
        ('base = "short.toml"\nseeds = [1]\n[grid]\n"gnss.outages.2.end_s" = [9.0]\n', ["index out of range"]),
        ('base = "short.toml"\nseeds = [1, 1]\n', ["each seed may appear once"]),
        ('base = "short.toml"\nseeds = {start = 1}\n', ["start, count"]),
        ('base = "nowhere.toml"\nseeds = [1]\n', ["nowhere.toml"]),
        ('base = "short.toml"\nseeds = [1]\n[overrides]\nimu.grade = "bogus"\n', ["[overrides]", "imu.grade"]),
        (
            'base = "short.toml"\nseeds = [1]\n[grid]\n'
            '"gnss.outages.0.start_s" = [6.5]\n"gnss.outages.0.end_s" = [6.0]\n',
            ["grid cell", "gnss.outages.0.start_s = 6.5"],
        ),
    ],
    ids=[
        *("top-key", "bad-value", "bad-key", "bad-index", "repeated-seed"),
        *("seed-table", "missing-base", "override", "cell"),
    ],
)
def test_bad_sweeps_name_the_file_axis_and_value(folder: Path, text: str, words: list[str]) -> None:
    with pytest.raises(SweepError) as info:
        load_sweep(_write(folder, text))
    assert str(info.value).startswith(str(folder / "bad.toml"))
    for word in words:
        assert word in str(info.value)


def test_cli_rejects_a_bad_sweep_before_any_work(folder: Path, env: dict[str, str]) -> None:
    bad = _write(folder, 'base = "short.toml"\nseeds = [1, 2]\n[grid]\n"imu.grade" = ["industrial", "bogus"]\n')
    done = subprocess.run(
        [sys.executable, "-m", "harness", "sweep", str(bad), "--out", str(folder / "never")],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "'imu.grade' = 'bogus'" in done.stderr and "Traceback" not in done.stderr
    assert not (folder / "never").exists()


# --- statistics ---------------------------------------------------------------------------------


def test_bootstrap_is_seeded_and_paired_verdicts_need_the_interval() -> None:
    values = np.arange(10.0)
    first, again = bootstrap(values, "k"), bootstrap(values, "k")
    assert first == again and first != bootstrap(values, "other") and RESAMPLES >= 1000
    mean, low, high = first["mean"]
    assert mean == 4.5 and low < mean < high and low > 0.0
    seeds = range(MIN_VERDICT_SEEDS + 2)
    rows = [
        {"cell": 0, "seed": s, "pipeline": p, "phase": "outage", "rms_m": v}
        for s in seeds
        for p, v in (("a", 1.0 + 0.01 * s), ("b", 2.0 + 0.02 * s), ("c", 1.0 + 0.01 * s + (0.5 if s % 2 else -0.5)))
    ]
    paired = paired_differences(pd.DataFrame(rows)).set_index(["a", "b"])
    assert paired.loc[("a", "b"), "verdict"] == "a better" and paired.loc[("a", "b"), "a_wins"] == 1.0
    assert paired.loc[("a", "c"), "verdict"] == "no difference shown"
    few = paired_differences(pd.DataFrame([r for r in rows if r["seed"] < 3]))
    assert few["verdict"].str.startswith("too few seeds").all()


def test_outage_ends_count_the_seeds_a_pipeline_ends_worse_than_ins_gnss() -> None:
    """Four seeds: "v" ends the outage at 10, 50, 30, 70 m against INS + GNSS at 40 m each, so it is
    worse on 2 of 4, median 40 m; its used fixes pool to 3 wrong of 20. Its estimate ends 20, 20, 30,
    30 m from INS + GNSS's, whose 99 % bound is 25 m: of the two worse ends, one (70 m, 30 m away) is
    beyond it. A seed where v has no end (NaN) is not counted; INS only is no contender; a sweep without
    an outage gives no rows."""
    rows = []
    for seed, (end, gap) in enumerate([(10.0, 20.0), (50.0, 20.0), (30.0, 30.0), (70.0, 30.0), (np.nan, np.nan)]):
        for pipeline, value, used, wrong, far in (
            ("INS only", 99.0, 0, 0, 90.0),
            ("INS + GNSS", 40.0, 0, 0, 0.0),
            ("v", end, 5, seed, gap),
        ):
            for phase in ("all", "outage"):
                rows.append(
                    {"cell": 0, "seed": seed, "pipeline": pipeline, "phase": phase, "used": used, "used_wrong": wrong}
                    | {"end_m": value if phase == "outage" else np.nan, "end_gap_m": far, "end_hpl99_m": 25.0}
                )
    frame = pd.DataFrame(rows)
    frame.loc[(frame["seed"] == 4), ["used", "used_wrong"]] = 0
    ends = outage_ends(frame)
    assert list(ends["pipeline"]) == ["v"]
    row = ends.iloc[0]
    assert (row.seeds, row.worse_seeds, row.beyond_seeds, row.median_m, row.reference_m) == (4, 2, 1, 40.0, 40.0)
    assert row.low_m <= row.median_m <= row.high_m
    assert row.wrong_fraction == pytest.approx((0 + 1 + 2 + 3) / 20)
    assert outage_ends(frame[frame["phase"] == "all"]).empty
    older = frame.assign(end_gap_m=np.nan)  # run folders written before the gap column existed
    assert np.isnan(outage_ends(older).iloc[0].beyond_seeds)


# --- running on Dask ------------------------------------------------------------------------------


@pytest.fixture
def cluster(folder: Path, env: dict[str, str]) -> Iterator[tuple[str, list[subprocess.Popen[str]]]]:
    """A `dask scheduler` and two `dask worker` processes (no nanny: the worker is the process) on loopback."""
    scheduler_file = folder / "scheduler.json"
    scheduler_file.unlink(missing_ok=True)
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env, "cwd": folder}
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0"]
        + ["--scheduler-file", str(scheduler_file), "--no-dashboard"],
        **quiet,  # type: ignore[call-overload]
    )
    procs = [scheduler]
    try:
        _wait_for(lambda: scheduler_file.is_file() and scheduler_file.stat().st_size, "the scheduler file", 60)
        address = json.loads(scheduler_file.read_text())["address"]
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny"]
                    + ["--host", "127.0.0.1", "--no-dashboard", "--death-timeout", "60"],
                    **quiet,  # type: ignore[call-overload]
                )
            )
        yield address, procs
    finally:
        _end(procs)


def test_sweep_survives_a_killed_worker_and_matches_one_process(
    folder: Path, env: dict[str, str], reference: Path, cluster: tuple[str, list[subprocess.Popen[str]]]
) -> None:
    address, procs = cluster
    workers = {p.pid: p for p in procs[1:]}
    sweep = _sweep(folder, env, "killed", "--scheduler", address)
    runs = folder / "killed" / "runs"
    try:

        def writing() -> int | None:  # a worker staging a run folder: kill it half-way through the write
            for path in runs.glob(".*.partial-*") if runs.is_dir() else ():
                pid = int(path.name.rsplit("-", 1)[1])
                if pid in workers:
                    return pid
            return None

        victim = int(str(_wait_for(writing, "a worker writing a run folder")))
        workers[victim].send_signal(signal.SIGKILL)
        workers[victim].wait(timeout=30)
        code, stdout, stderr = _finish(sweep)
    finally:
        _end([sweep])
    assert code == 0, stderr
    _same_result(folder / "killed", reference)


def test_interrupted_sweep_resumes_without_redoing_runs(folder: Path, env: dict[str, str], reference: Path) -> None:
    runs = folder / "resumed" / "runs"
    first = _sweep(folder, env, "resumed", "--workers", "1")
    try:
        _wait_for(lambda: runs.is_dir() and any(runs.glob(f"*/{DONE_MARKER}")), "the first completed run")
        first.send_signal(signal.SIGTERM)
        code, _, stderr = _finish(first)
    finally:
        _end([first])
    assert code == 130 and "run the same command to resume" in stderr, stderr
    done = {p.parent.name: p.stat().st_mtime_ns for p in runs.glob(f"*/{DONE_MARKER}")}
    assert 1 <= len(done) < RUNS
    assert not (folder / "resumed" / "sweep.md").exists()
    second = _sweep(folder, env, "resumed", "--workers", "1")
    try:
        code, stdout, stderr = _finish(second)
    finally:
        _end([second])
    assert code == 0, stderr
    assert f"{len(done)} of {RUNS} runs were complete already" in stdout
    assert {name: (runs / name / DONE_MARKER).stat().st_mtime_ns for name in done} == done  # not flown again
    _same_result(folder / "resumed", reference)
