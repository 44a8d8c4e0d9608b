"""Scenario validation: each kind of bad input gets its own message; hashing is canonical."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from harness.errors import ScenarioError
from harness.fusion.ekf import FilterConfig
from harness.navigation import filter_config
from harness.resources import SCENARIOS_DIR
from harness.rng import generator
from harness.scenario import list_scenarios, load_scenario
from harness.vision.svr import DEFAULT_MODEL_PATH as SHIPPED_MODEL

from .conftest import REPO

GOOD = """
name = "t"
seed = 4
[flight]
waypoints_deg = [[-23.21, -45.91, 400.0], [-23.19, -45.91, 400.0]]
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_defaults_fill_in_and_units_convert(tmp_path: Path) -> None:
    s = load_scenario(_write(tmp_path, GOOD))
    assert s.map.source == "synthetic" and s.map.gsd_m == 0.5
    assert s.camera.size_px == (320, 240)
    assert s.camera.fov_rad == pytest.approx(1.0471975511965976)
    assert s.flight.truth_rate_hz == 120.0


def test_hash_ignores_formatting_but_not_values(tmp_path: Path) -> None:
    a = load_scenario(_write(tmp_path, GOOD, "a.toml"))
    reordered = (
        '# comment\nseed = 4\nname = "t"\n[flight]\nwaypoints_deg = [[-23.21, -45.91, 400], [-23.19, -45.91, 400]]\n'
    )
    b = load_scenario(_write(tmp_path, reordered, "b.toml"))
    c = load_scenario(_write(tmp_path, GOOD.replace("seed = 4", "seed = 5"), "c.toml"))
    assert a.content_hash() == b.content_hash()
    assert a.content_hash() != c.content_hash()
    assert len(a.content_hash()) == 12


def test_hash_ignores_defaults_written_out(tmp_path: Path) -> None:
    """Spelling out a default (the truth rate, the IMU grade) is the same scenario; changing it is not."""
    a = load_scenario(_write(tmp_path, GOOD, "a.toml"))
    b = load_scenario(_write(tmp_path, GOOD + '[imu]\ngrade = "industrial"\nrate_hz = 200.0\n', "b.toml"))
    c = load_scenario(_write(tmp_path, GOOD + '[imu]\ngrade = "consumer"\n', "c.toml"))
    assert a.content_hash() == b.content_hash() != c.content_hash()


def test_hash_covers_the_contents_of_the_files_a_scenario_names(tmp_path: Path) -> None:
    """The same text naming an edited SVR model (or map, log, script) is another scenario."""
    model = tmp_path / "model.json"
    model.write_text(SHIPPED_MODEL.read_text())
    text = GOOD + '[pipelines]\nsvr_model = "model.json"\n'
    before = load_scenario(_write(tmp_path, text, "m.toml"))
    assert before.named_files() == {"pipelines.svr_model": model.resolve()}
    first = before.content_hash()
    assert load_scenario(_write(tmp_path, text, "m2.toml")).content_hash() == first  # same bytes, same hash
    model.write_text(SHIPPED_MODEL.read_text().replace("{", "{ ", 1))
    assert load_scenario(_write(tmp_path, text, "m.toml")).content_hash() != first


BAD_CASES = {
    "recorded imu without a log": (GOOD + '[imu]\nsource = "log"\n', ["imu.source = 'log'", "flight.source = 'log'"]),
    "unknown key": (GOOD + "[camera]\nfov = 50\n", ["camera.fov", "unknown key", "fov_deg"]),
    "wrong type": (GOOD.replace("seed = 4", 'seed = "four"'), ["seed", "valid integer"]),
    "out of range": (GOOD + "[camera]\nfov_deg = 170\n", ["camera.fov_deg", "less than or equal to 120"]),
    "missing map file": (
        GOOD + '[map]\nsource = "file"\npath = "nowhere.tif"\n',
        ["map.path", "file not found", "nowhere.tif"],
    ),
    "empty waypoints": (
        GOOD.replace("[[-23.21, -45.91, 400.0], [-23.19, -45.91, 400.0]]", "[]"),
        ["flight.waypoints_deg", "at least 2"],
    ),
    "bad choice": (GOOD + '[map]\nsource = "satellite"\n', ["map.source", "'synthetic' or 'file'"]),
    "not toml": ("name = \n", ["not valid TOML"]),
    "spoofer ends first": (
        GOOD + "[gnss]\nspoofer = { start_s = 50.0, end_s = 20.0 }\n",
        ["gnss.spoofer", "end_s (20.0) must be after start_s (50.0)"],
    ),
    "jammer kind": (
        GOOD + '[gnss]\njammers = [{ position_deg = [-23.2, -45.9], kind = "laser" }]\n',
        ["gnss.jammers.0.kind", "'wideband', 'matched' or 'cw'"],
    ),
    "scintillation s4": (
        GOOD + "[gnss]\nscintillation = [{ start_s = 0.0, end_s = 10.0, s4 = 3.0 }]\n",
        ["gnss.scintillation.0.s4", "less than or equal to 1.5"],
    ),
    "clock of unknown architecture": (
        GOOD + "[timing]\nclock_ns = { N7 = 20.0 }\n",
        ["timing.clock_ns", "unknown architecture 'N7'"],
    ),
    "clock source": (GOOD + '[timing]\nclock = "vivado"\n', ["timing.clock", "'paper' or 'estimate'"]),
    "routing factor": (
        GOOD + "[timing]\nrouting_factor = 0.5\n",
        ["timing.routing_factor", "greater than or equal to 1"],
    ),
    "dpr candidate": (GOOD + '[dpr]\ncandidates = ["N1", "ROM"]\n', ["dpr.candidates.1", "'N1', 'N3' or 'N9'"]),
    "dpr candidate twice": (GOOD + '[dpr]\ncandidates = ["N1", "N1"]\n', ["dpr.candidates", "at most once"]),
    "dpr budget": (GOOD + "[dpr]\nlatency_budget_denied_s = 0\n", ["dpr.latency_budget_denied_s", "greater than 0"]),
    "dpr bitstream": (GOOD + '[dpr]\nbitstream = "full"\n', ["dpr.bitstream", "'region-share' or 'paper'"]),
    "fusion mode": (
        GOOD + '[fusion]\nvision_with_gnss = "trust"\n',
        ["fusion.vision_with_gnss", "'calibrate' or 'navigate'"],
    ),
    "imu grade": (GOOD + '[imu]\ngrade = "mems"\n', ["imu.grade", "'consumer', 'industrial' or 'tactical'"]),
}


def test_the_fusion_section_reaches_the_filter(tmp_path: Path) -> None:
    """``[fusion]`` settings become the filter's; left out, they are the filter's own defaults."""
    default = filter_config(load_scenario(_write(tmp_path, GOOD, "a.toml")))
    assert (default.vision_with_gnss, default.gate_probability, default.vision_reacquire_count) == (
        FilterConfig().vision_with_gnss,
        FilterConfig().gate_probability,
        FilterConfig().vision_reacquire_count,
    )
    text = GOOD + '[imu]\ngrade = "tactical"\n[fusion]\nvision_with_gnss = "navigate"\ngate_probability = 0.999\n'
    config = filter_config(load_scenario(_write(tmp_path, text + "vision_reacquire_count = 5\n", "b.toml")))
    assert config.imu_grade == "tactical"
    assert (config.vision_with_gnss, config.gate_probability, config.vision_reacquire_count) == ("navigate", 0.999, 5)


@pytest.mark.parametrize("case", list(BAD_CASES), ids=list(BAD_CASES))
def test_bad_input_names_file_key_and_allowed(tmp_path: Path, case: str) -> None:
    text, expected = BAD_CASES[case]
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert str(path) in message
    for part in expected:
        assert part in message, f"{part!r} missing from:\n{message}"


@pytest.mark.parametrize("case", ["unknown key", "missing map file", "empty waypoints"])
def test_cli_exits_2_without_traceback(tmp_path: Path, case: str) -> None:
    path = _write(tmp_path, BAD_CASES[case][0])
    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", "run", str(path), "--results", str(tmp_path / "runs")],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert BAD_CASES[case][1][0] in proc.stderr
    assert not (tmp_path / "runs").exists()


def test_missing_scenario_file_exits_2(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", "run", str(tmp_path / "none.toml")],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 2 and "scenario file not found" in proc.stderr


def test_committed_scenarios_all_validate() -> None:
    found = list_scenarios(SCENARIOS_DIR)
    assert any(p.name == "default.toml" for p, _ in found)
    for path, scenario in found:
        assert not isinstance(scenario, ScenarioError), f"{path}: {scenario}"


def test_named_generators_are_independent_of_each_other() -> None:
    a1 = generator(7, "camera.noise").normal(size=5)
    generator(7, "imu.noise").normal(size=100)  # another component drawing does not disturb camera.noise
    a2 = generator(7, "camera.noise").normal(size=5)
    b = generator(7, "imu.noise").normal(size=5)
    c = generator(8, "camera.noise").normal(size=5)
    assert (a1 == a2).all()
    assert not (a1 == b).any()
    assert not (a1 == c).any()


def test_shipped_scenarios_load_by_name_from_any_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert load_scenario("default").source_path == SCENARIOS_DIR / "default.toml"
    assert load_scenario("cross-date-idaho.toml").name == "cross-date-idaho"
    with pytest.raises(ScenarioError, match="no shipped scenario of that name; shipped: .*default"):
        load_scenario("no-such-scenario")
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario("sub/default.toml")  # a path is never looked up among the shipped names
