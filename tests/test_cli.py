"""The command line as a user meets it: usage errors and interrupts end with a status and a message,
never a traceback."""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import REPO
from .test_mission import NO_FILES, SHORT


def _harness(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=120
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((), "Usage"),
        (("--bogus",), "No such option: --bogus"),
        (("frobnicate",), "No such command 'frobnicate'"),
        (("run", "--nope"), "No such option: --nope"),
    ],
    ids=["no-arguments", "unknown-option", "unknown-command", "unknown-run-option"],
)
def test_usage_errors_exit_2_without_a_traceback(args: tuple[str, ...], message: str, tmp_path: Path) -> None:
    proc = _harness(*args, cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stdout + proc.stderr
    assert message in proc.stdout + proc.stderr


def test_sigterm_ends_a_run_with_130_and_leaves_nothing(tmp_path: Path) -> None:
    """What `timeout` and CI cancellation send: the run stops, says so, exits 130, and no results folder
    (complete or staged) is left behind."""
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT.format(seed=5))
    results = tmp_path / "runs"
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.cli", "run", str(scenario), "--results", str(results)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    assert proc.stderr is not None
    first = proc.stderr.readline()  # "scenario short (hash ...)": the handlers are installed, the run begins
    assert first.startswith("scenario short"), first
    time.sleep(1.0)  # inside the tile, flight or camera stage
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not results.exists() or not any(results.iterdir())


def test_version_and_python_dash_m(tmp_path: Path) -> None:
    from harness import __version__

    for command in ([sys.executable, "-m", "harness", "--version"], [sys.executable, "-m", "harness.cli", "--version"]):
        proc = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=60)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.startswith(f"harness {__version__}")


def test_an_unknown_pipeline_fails_before_the_flight(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Naming the file, the key and the known detectors, before any flying or rendering; from the CLI,
    exit 2 without a traceback and no results folder."""
    import harness.mission as mission
    from harness.errors import ScenarioError
    from harness.scenario import load_scenario

    scenario = tmp_path / "bad.toml"
    scenario.write_text(SHORT.format(seed=1).replace('"canny/ccorr"', '"canyn"'))

    def no_flight(*args: object, **kwargs: object) -> None:
        raise AssertionError("the flight started before the pipelines were checked")

    monkeypatch.setattr(mission, "fly", no_flight)
    with pytest.raises(ScenarioError, match="pipelines.compare.*canyn.*canny"):
        mission.run_mission(load_scenario(scenario))
    proc = _harness("run", str(scenario), "--results", str(tmp_path / "runs"), "--quiet", cwd=REPO)
    assert proc.returncode == 2
    assert "canyn" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_a_narrow_or_piped_table_never_cuts_a_pipeline_name() -> None:
    import io

    from rich.console import Console

    from harness.cli import _print_table

    buffer = io.StringIO()
    name = "svr-float-hm/ncc [stream 1/10]"
    columns = ("pipeline", *(f"a long column header number {i} (m)" for i in range(12)))
    _print_table("t", columns, ((name, *("12.34",) * 12),), Console(file=buffer, width=100))
    text = buffer.getvalue()
    assert name in text  # whole, brackets included (not taken for markup)
    assert "…" not in text.split("\n", 2)[-1].split("┡", 1)[-1]  # no cell of the body ends in an ellipsis


def test_a_run_without_a_single_usable_frame_says_so_and_exits_3(tmp_path: Path) -> None:
    """A 120 degree lens over a 1 km tile: every footprint leaves the tile, so no vision pipeline uses a
    fix; the run warns in its table and on stderr and exits 3, or 0 with --allow-empty."""
    scenario = tmp_path / "wide.toml"
    scenario.write_text(SHORT.format(seed=2).replace("[camera]\n", "[camera]\nfov_deg = 120.0\n") + NO_FILES)
    runs = tmp_path / "runs"
    proc = _harness("run", str(scenario), "--results", str(runs), "--quiet", cwd=REPO)
    assert proc.returncode == 3, proc.stderr
    assert "no vision pipeline used a single visual fix" in proc.stderr and "Traceback" not in proc.stderr
    (folder,) = runs.iterdir()
    assert "no vision pipeline used a single visual fix" in (folder / "table.md").read_text()
    again = _harness("run", str(scenario), "--results", str(runs), "--quiet", "--allow-empty", cwd=REPO)
    assert again.returncode == 0, again.stderr


def test_a_truncated_geotiff_fails_before_the_flight_naming_the_file_and_block(tmp_path: Path) -> None:
    import numpy as np
    import rasterio
    from affine import Affine

    path = tmp_path / "cut.tif"
    rng = np.random.default_rng(0)
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=1024,
        height=1024,
        count=3,
        dtype="uint8",
        crs="EPSG:31983",
        transform=Affine(1.0, 0.0, 333000.0, 0.0, -1.0, 7433000.0),
        tiled=True,
        blockxsize=256,
        blockysize=256,
    ) as dst:
        dst.write(rng.integers(0, 256, size=(3, 1024, 1024), dtype=np.uint8))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 6 // 10])
    scenario = tmp_path / "cut.toml"
    scenario.write_text(
        f'name = "cut"\n[map]\nsource = "file"\npath = "{path}"\n'
        "[flight]\nwaypoints_deg = [[-23.2, -45.9, 300.0], [-23.199, -45.9, 300.0]]\n"
    )
    proc = _harness("run", str(scenario), "--results", str(tmp_path / "runs"), "--quiet", cwd=REPO)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert str(path) in proc.stderr and "block row" in proc.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_cache_lists_its_items_with_their_sizes_and_clears_them(tmp_path: Path) -> None:
    import os

    cache = tmp_path / "cache"
    (cache / "rtl").mkdir(parents=True)
    (cache / "rtl" / "table.json").write_bytes(b"x" * 3 * 2**20)
    (cache / "synthetic-abc-map.tif").write_bytes(b"y" * 2**20)
    env = {**os.environ, "HARNESS_CACHE_DIR": str(cache)}
    shown = subprocess.run(
        [sys.executable, "-m", "harness", "cache"], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=60
    )
    assert shown.returncode == 0, shown.stderr
    assert "rtl" in shown.stdout and "3.0" in shown.stdout and "synthetic-abc-map.tif" in shown.stdout
    assert "total 4.0 MiB" in shown.stdout
    cleared = subprocess.run(
        [sys.executable, "-m", "harness", "cache", "--clear"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=60,
    )
    assert cleared.returncode == 0 and "4.0 MiB freed" in cleared.stdout
    assert cache.is_dir() and not any(cache.iterdir())


@pytest.mark.parametrize("command", ["run", "reproduce", "hardware", "train", "accuracy", "synth", "processor"])
def test_every_command_that_draws_progress_offers_quiet(command: str, tmp_path: Path) -> None:
    proc = _harness(command, "--help", cwd=tmp_path)
    assert proc.returncode == 0 and "--quiet" in proc.stdout


def test_shell_completion_script_is_available(tmp_path: Path) -> None:
    """For bash, named: typer otherwise detects the shell from the parent processes, which a test
    runner started without a shell (CI, nohup) does not have ("Shell  not supported")."""
    import os

    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", "--show-completion", "bash"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        env={**os.environ, "_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    assert "complete -o default -F" in proc.stdout and "harness" in proc.stdout


def test_staging_folders_of_dead_processes_are_removed_by_the_next_run(tmp_path: Path) -> None:
    """What a SIGKILL leaves: hidden .<run>.partial-<pid> folders. The next run into the same results
    folder removes those whose process is gone and leaves a live one alone."""
    import os

    from harness.io.results import staged_dir

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    runs = tmp_path / "runs"
    dead = runs / f".old-123.partial-{gone.pid}"
    live = runs / f".other-456.partial-{os.getppid()}"
    for folder in (dead, live):
        (folder / "plots").mkdir(parents=True)
    with staged_dir(runs / "new-789") as staging:
        (staging / "table.md").write_text("x")
    assert not dead.exists() and live.exists() and (runs / "new-789" / "table.md").exists()


def test_train_writes_where_asked_and_says_how_to_use_it(tmp_path: Path) -> None:
    model = tmp_path / "models" / "mine.json"
    proc = _harness("train", "--model", str(model), "--report", str(tmp_path / "k.md"), "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"use it with: harness run SCENARIO --model {model}" in proc.stdout.replace("\n", "")
    assert model.read_bytes() == (REPO / "harness" / "data" / "svr_model.json").read_bytes()  # deterministic


def test_an_unwritable_output_is_a_clear_error(tmp_path: Path) -> None:
    taken = tmp_path / "taken.json"
    (taken / "inside").mkdir(parents=True)  # a folder where the file should go: the rename fails, even as root
    proc = _harness("train", "--model", str(taken), "--report", str(tmp_path / "k.md"), "--quiet", cwd=tmp_path)
    assert proc.returncode == 2 and "cannot write" in proc.stderr and "Traceback" not in proc.stderr
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary file left


@pytest.mark.slow
@pytest.mark.skipif(
    any(shutil.which(tool) is None for tool in ("ghdl", "yosys", "verilator")),
    reason="ghdl, yosys and verilator are needed (sudo apt-get install ghdl yosys verilator)",
)
def test_hardware_writes_the_architecture_table(tmp_path: Path) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(
        SHORT.format(seed=3).replace('compare = ["svr-float", "canny/ccorr"]', 'compare = ["sobel"]')
        + NO_FILES
        + "[gnss]\noutages = [{ start_s = 5.0, end_s = 30.0 }]\n"  # the DPR core switches N1 -> N3 at about 6 s
    )
    out = tmp_path / "hw.md"
    proc = subprocess.run(
        [sys.executable, "-m", "harness", "hardware", str(scenario), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    page = out.read_text()
    rows = {
        cells[1]: cells
        for line in page.splitlines()
        if line.startswith(("| N", "| ROM", "| DPR"))
        for cells in [[cell.strip() for cell in line.split("|")]]
    }
    cores = ("N1", "N3", "N9", "ROM", "N1 literal", "N3 literal", "N9 literal")
    ours = {arch: f"{arch}, our clock" for arch in (*cores, "DPR literal N1 / N3")}
    a9 = {arch: f"{arch}, with A9 stages" for arch in ours}
    on_energy = [f"DPR literal N1 / N3 (energy budget){s}" for s in ("", ", our clock", ", with A9 stages")]
    assert set(rows) == {*ours, *ours.values(), *a9.values(), *on_energy}
    on_energy_rows = [rows.pop(label) for label in on_energy]
    dpr = rows.pop("DPR literal N1 / N3"), rows.pop("DPR literal N1 / N3, our clock")
    dpr_a9 = rows.pop(a9["DPR literal N1 / N3"])
    header = next(line for line in page.splitlines() if line.startswith("| architecture"))
    column = {name.strip(): i for i, name in enumerate(header.split("|"))}
    latency, used = column["latency per frame (ms)"], column["frames processed / dropped"]
    stages_ms = float(
        re.search(r"\+ Cortex-A9 .*? ([\d.]+) ms \(orthorectify", rows[a9["N9"]][column["timing model"]]).group(1)
    )
    assert stages_ms > 10.0  # the processor stages: tens to hundreds of ms
    for arch in cores:  # each frame's stages added to the classifier, which then keeps up with fewer frames
        with_a9 = rows.pop(a9[arch])
        # the mean over the frames processed of their own stages: about the nominal frame's (at the floor)
        added_ms = float(with_a9[latency]) - float(rows[arch][latency])
        assert 0.8 * stages_ms < added_ms < 4 * stages_ms
        assert int(with_a9[used].split("/")[0]) <= int(rows[arch][used].split("/")[0])
    assert f"+ Cortex-A9 (ZYNQ-7020 PS, 650 MHz) {stages_ms:.1f} ms" in dpr_a9[column["timing model"]]
    formula = {"N1": 528, "N3": 180, "N9": 64, "ROM": 1, "N1 literal": 531, "N3 literal": 183, "N9 literal": 67}
    for arch in rows:
        assert int(rows[arch][2]) == formula[arch.split(",")[0]]  # 58 x 9 / N + 6 (binary), + 9 (literal)
    energy, flight = "energy per frame at the paper's energy per cycle (mJ)", "energy per flight (mJ)"
    paper_mw = {"N1": 5.0, "N3": 19.0, "N9": 7.0}  # the paper's, without DPR
    for arch, power_mw in ((f"{a}{family}", mw) for family in ("", " literal") for a, mw in paper_mw.items()):
        latency_ms = float(rows[arch][column["latency per frame (ms)"]])  # at the paper's clock
        ours_ms = float(rows[ours[arch]][column["latency per frame (ms)"]])
        assert ours_ms < latency_ms / 2 and "estimate" in rows[ours[arch]][column["timing model"]]
        for row in (rows[arch], rows[ours[arch]]):  # the same energy per cycle at either clock
            processed = int(row[column["frames processed / dropped"]].split("/")[0])
            assert float(row[column[energy]]) == pytest.approx(power_mw * latency_ms * 1e-3, abs=1e-3)
            assert float(row[column[flight]]) == pytest.approx(float(row[column[energy]]) * processed, abs=0.1)
    assert int(rows["N9 literal"][column["LUTs"]]) > 2 * int(rows["N9"][column["LUTs"]])  # 18-bit datapath
    estimate = "energy per frame, our estimate from net toggles (mJ)"
    assert {row[column[estimate]] for row in rows.values()} == {"-"}  # harness synth --simulate never ran here
    assert rows["ROM"][column[flight]] == "-"
    dpr_timing = dpr[0][column["timing model"]]
    tokens, fill = (int(v) for v in re.search(r"(\d+) tokens .* \+ (\d+) cycles", dpr_timing).groups())
    frame_cycles = int(re.search(r"(\d+) cycles per frame", rows["N1"][column["timing model"]]).group(1))
    assert frame_cycles == tokens * 528 + fill  # edge_stream: every pixel a token, + its fill
    per_frame = (7.0 * (531 * tokens + fill) * 50e-9, 9.0 * (183 * tokens + fill) * 120e-9)  # mJ: paper's, DPR
    # at the paper's clocks with DPR (N1 2 s a frame, N3 1.6 s): N1 while GNSS positions arrive (the lower
    # power), N3 in the outage (the 1.8 s budget); at ours (0.3 and 0.1 s) N1 fits both budgets
    for row, switches in zip(dpr, ("1", "0"), strict=True):
        assert row[column["cycles/window"]] == "531 / 183" and row[column["reconfigurations"]] == switches
        assert "budget 2.5 s, 1.8 s without GNSS" in row[column["timing model"]]
        processed = int(row[column["frames processed / dropped"]].split("/")[0])
        assert min(per_frame) * processed <= float(row[column[flight]]) + 0.05 <= max(per_frame) * processed + 0.1
    assert int(dpr[0][column["frames processed / dropped"]].split("/")[0]) < int(
        dpr[1][column["frames processed / dropped"]].split("/")[0]
    )  # at our clock the core keeps up with more frames
    for row in on_energy_rows:
        assert "energy budget 15 mJ, 20 mJ without GNSS" in row[column["timing model"]]
    # energy per frame in the paper's energy per cycle, the same at any clock (N1 14.3 mJ, N3 15.2): N1 with GNSS
    # (only it fits 15 mJ), N3 in the outage (both fit 20 mJ: the faster), at the paper's clock as the latency
    # budget does; at ours the latency budget holds N1 (it fits both), the energy budget still moves
    assert on_energy_rows[0][column["reconfigurations"]] == dpr[0][column["reconfigurations"]] == "1"
    assert on_energy_rows[1][column["reconfigurations"]] == "1" and dpr[1][column["reconfigurations"]] == "0"
    assert per_frame[0] < 15.0 < per_frame[1] < 20.0
    assert f"`{scenario}`" in page and "Made with Python" in page


def test_a_remote_mavlink_target_is_refused_before_the_flight(tmp_path: Path) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT.format(seed=1))
    runs = tmp_path / "runs"
    proc = _harness("run", str(scenario), "--results", str(runs), "--mavlink", "udpout:10.1.2.3:14550", cwd=REPO)
    assert proc.returncode == 2 and "--mavlink-allow-remote" in proc.stderr and "Traceback" not in proc.stderr
    assert "flight" not in proc.stderr.lower() and not runs.exists()


def test_run_streams_its_telemetry_to_a_loopback_listener(tmp_path: Path) -> None:
    import threading

    from pymavlink import mavutil

    listener = mavutil.mavlink_connection("udpin:127.0.0.1:0")
    port = listener.port.getsockname()[1]
    received: list[str] = []
    stop = threading.Event()

    def drain() -> None:
        while not stop.is_set():
            if (m := listener.recv_match(blocking=True, timeout=0.2)) is not None:
                received.append(m.get_type())

    reader = threading.Thread(target=drain)
    reader.start()
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT.format(seed=1))
    try:
        proc = _harness(
            "run", str(scenario), "--results", str(tmp_path / "runs"), "--quiet", "--plot-format", "svg",
            "--mavlink", f"udpout:127.0.0.1:{port}", "--mavlink-speedup", "20", cwd=REPO,
        )  # fmt: skip
        time.sleep(0.5)
    finally:
        stop.set()
        reader.join()
        listener.close()
    assert proc.returncode == 0, proc.stderr
    assert "MAVLink messages sent" in proc.stdout
    for kind in ("HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "GPS_RAW_INT", "STATUSTEXT"):
        assert kind in received, kind
    (folder,) = (tmp_path / "runs").iterdir()
    assert (folder / "telemetry.tlog").stat().st_size > 10_000
