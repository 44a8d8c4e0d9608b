"""The energy estimate: Verilator toggle coverage parsed right, the calibration arithmetic, and a real
toggle count whose input part is known exactly."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from harness.hw import power
from harness.hw.power import (
    DEFAULT_TOGGLE_RATE,
    FRAME_WINDOWS_320X240,
    FrameStimulus,
    ToggleActivity,
    energy_per_toggle_j,
    energy_section,
    parse_toggle_coverage,
    toggle_activity,
)
from harness.hw.synth import LITERAL_TOP, NetlistCheck, run_testbench, simulated_design

needs_verilator = pytest.mark.skipif(
    any(shutil.which(t) is None for t in ("ghdl", "yosys", "verilator")),
    reason="ghdl, yosys or verilator not on PATH: install with 'sudo apt-get install ghdl yosys verilator'",
)


def _point(signal: str, scope: str, count: int, page: str = "v_toggle/svm_core") -> str:
    keys = {"f": "netlist.v", "l": "12", "n": "3", "page": page, "o": signal, "h": scope}
    return "C '" + "".join(f"\x01{k}\x02{v}" for k, v in keys.items()) + f"' {count}"


def test_toggle_coverage_counts_the_top_nets_only_without_the_clock() -> None:
    text = "\n".join(
        [
            "# SystemC::Coverage-3",
            _point("acc_o[0]", "TOP.tb.dut", 7),
            _point("n12_q[3]", "TOP.tb.dut", 5),
            _point("clk_i", "TOP.tb.dut", 1000),  # the clock is not a data net
            _point("O", "TOP.tb.dut._0123_", 40),  # inside a cell model
            _point("win[2]", "TOP.tb", 9),  # the testbench's own
            _point("acc_o[1]", "TOP.tb.dut", 3, page="v_line/svm_core"),  # not a toggle point
        ]
    )
    assert parse_toggle_coverage(text) == {"acc_o[0]": 7, "n12_q[3]": 5}


def test_energy_per_toggle_is_the_papers_power_at_the_default_toggle_rate() -> None:
    low, high = energy_per_toggle_j()
    # N9: 7 mW x 50 ns over 12.5 % of 8328 + 792 nets; N1: 5 mW x 100 ns over 12.5 % of 969 + 535
    assert low == pytest.approx(7e-3 * 50e-9 / (DEFAULT_TOGGLE_RATE * 9120))
    assert high == pytest.approx(5e-3 * 100e-9 / (DEFAULT_TOGGLE_RATE * 1504))
    assert high / low == pytest.approx(8.66, abs=0.01)
    activity = ToggleActivity("N9", "svm_core", False, net_bits=1000, toggles=512 * 2000, cycles=512 * 64)
    assert activity.per_window == 2000 and activity.rate == pytest.approx(2000 / (1000 * 64))
    assert activity.energy_per_window_j() == pytest.approx((2000 * low, 2000 * high))


def test_energy_section_labels_the_estimate_and_keys_cycles_by_design() -> None:
    checks = [
        NetlistCheck("N9", "svm_core", "verilator", np.zeros(512), np.zeros(512), 64, 64, 1.0),
        NetlistCheck("N9", LITERAL_TOP, "verilator", np.zeros(512), np.zeros(512), 67, 67, 1.0),
        NetlistCheck("N9", LITERAL_TOP, "verilator", np.zeros(512), np.zeros(512), 68, 68, 1.0, constants=True),
    ]
    activities = [
        ToggleActivity("N9", "svm_core", False, 1000, 2544 * 2000, 2544 * 64, 2544, 40, 3, "frame 7 of default"),
        ToggleActivity("N9", LITERAL_TOP, False, 9000, 2544 * 30000, 2544 * 67, 2544, 10**6, 4690, "frame 7"),
        ToggleActivity("N9", LITERAL_TOP, True, 8000, 2544 * 20000, 2544 * 68, 2544, 0, 3, "frame 7"),
    ]
    page = energy_section(checks, activities)
    assert "not a measurement" in page and "UG904" in page and "frame 7 of default" in page
    low, high = energy_per_toggle_j()
    frame = f"{2000 * low * FRAME_WINDOWS_320X240 * 1e3:.3g} to {2000 * high * FRAME_WINDOWS_320X240 * 1e3:.3g}"
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in page.splitlines() if line.startswith("| N9")]
    assert rows[0][:5] == ["N9 (binary)", "1000", "64", "2000", "0.031"] and rows[0][6] == frame
    assert rows[1][:4] == ["N9 (paper-literal)", "9000", "67", "30000"]
    assert rows[1][7] == f"4690: {1e6 * low * 1e6:.3g} to {1e6 * high * 1e6:.3g}"  # the load, counted apart
    assert rows[2][:4] == ["N9 (paper-literal, constants)", "8000", "68", "20000"]
    assert "Not measured yet" in energy_section(checks, ())


_INDEX_ORDER = FrameStimulus(np.arange(512), "the 512 windows in index order", 0.5, 0.5)


@needs_verilator
def test_a_real_toggle_count_sees_the_windows_counting_up(monkeypatch: pytest.MonkeyPatch) -> None:
    """The ROM's testbench offers windows 0..511 in turn, then 0: its 9 input bits toggle
    511 + 255 + ... + 1 = 1013 times counting up, and 9 more back to 0; the run that stops after reset
    (3 cycles: a ROM has no model to write) is counted apart and taken off."""
    run = run_testbench(simulated_design("ROM", literal=False), "verilator", coverage=True)
    assert run.coverage is not None and run.load_coverage is not None
    counts, load = parse_toggle_coverage(run.coverage), parse_toggle_coverage(run.load_coverage)
    assert sum(n for name, n in counts.items() if name.startswith("window_i[")) == 1013 + 9
    assert sum(1 for name in counts if name.startswith("window_i[")) == 9
    assert sum(n for name, n in load.items() if name.startswith("window_i[")) == 0  # window 0 during reset
    assert all(load[name] <= counts[name] for name in load)  # the load run is the full run's beginning
    monkeypatch.setattr(power, "run_testbench", lambda *args, **kwargs: run)  # the same run, not a second build
    activity = toggle_activity("ROM", stimulus=_INDEX_ORDER, use_cache=False)
    assert activity.net_bits == len(counts) and activity.windows == 512 and activity.load_cycles == 3
    assert activity.toggles == sum(counts.values()) - sum(load.values()) and activity.load_toggles == sum(load.values())
    assert activity.cycles >= 511 and 0 < activity.rate < 1 and activity.stimulus == _INDEX_ORDER.source


def test_a_toggle_count_whose_decisions_are_wrong_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """The count checks the netlist's decisions on the stimulus against the truth table: one flipped, refused."""
    from types import SimpleNamespace

    from harness.hw.synth import SynthError, TestbenchRun
    from harness.vision.fixedpoint import FixedPointModel
    from harness.vision.svr import load_model
    from harness.vision.windows import all_patterns

    truth = FixedPointModel.from_model(load_model()).classify(all_patterns())
    decisions = truth.copy()
    decisions[300] ^= 1
    lines = [f"T {k} {3 + k}" for k in range(512)] + [f"R {k} {d} 0 {4 + k}" for k, d in enumerate(decisions)]
    coverage = "\n".join([_point("edge_o", "TOP.tb.dut", 5)])
    design = SimpleNamespace(top="svm_rom")  # all toggle_activity reads of the design here
    run = TestbenchRun(design, "verilator", "\n".join(lines), coverage, 1.0, coverage)  # type: ignore[arg-type]
    monkeypatch.setattr(power, "simulated_design", lambda *args, **kwargs: design)
    monkeypatch.setattr(power, "_cached", lambda *args: None)
    monkeypatch.setattr(power, "run_testbench", lambda *args, **kwargs: run)
    monkeypatch.setattr(power, "write_json_atomic", lambda *args: pytest.fail("a refused count is not cached"))
    with pytest.raises(SynthError, match="1 of the stimulus' 512 decisions"):
        toggle_activity("ROM", stimulus=_INDEX_ORDER, use_cache=False)


def test_hardware_rows_estimate_each_frame_with_the_architecture_that_classified_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The estimate reads the cached counts: per frame the mean over the frames of their architecture's;
    "-" when a count was never made (harness synth --simulate) or without Verilator. The paper-literal
    rows read the loadable netlist's count."""
    from harness.hw import report

    toggles = {"N1": 1000, "N9": 3000}  # per window
    asked: list[tuple[str, bool, bool]] = []

    def cached(arch: str, *, literal: bool, constants: bool = False) -> ToggleActivity | None:
        asked.append((arch, literal, constants))
        return ToggleActivity(arch, "svm_core", False, 1, 512 * toggles[arch], 1) if arch in toggles else None

    monkeypatch.setattr(report, "cached_toggle_activity", cached)
    monkeypatch.setattr(report.shutil, "which", lambda tool: "/usr/bin/" + tool)
    low, high = energy_per_toggle_j()
    # three frames on N1, one on N9, of 100 windows: 100 x (3 x 1000 + 3000) / 4 toggles a frame
    text = report._estimated_frame_energy(["N1", "N1", "N9", "N1"], 100, False)
    assert text == f"{1500 * 100 * low * 1e3:.3g} to {1500 * 100 * high * 1e3:.3g}"
    assert set(asked) == {("N1", False, False), ("N9", False, False)}
    report._estimated_frame_energy(["N9"], 100, True)
    assert asked[-1] == ("N9", True, False)  # the loadable core, as the pipelines fly it
    assert report._estimated_frame_energy(["N1", "N3"], 100, False) == "-"  # N3 never counted
    assert report._estimated_frame_energy([], 100, False) == "-"
    monkeypatch.setattr(report.shutil, "which", lambda tool: None)
    assert report._estimated_frame_energy(["N1"], 100, False) == "-"


def test_the_stimulus_is_whole_rows_of_windows_of_a_real_frame_spread_over_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """Three rows of the default scenario's middle frame: the first, the middle and the last row of windows,
    318 windows each (320 x 240 camera); edges in both shares; cached by the scenario's contents."""
    stimulus = power.frame_stimulus(rows=3)
    assert stimulus.codes.shape == (3 * 318,) and stimulus.codes.min() >= 0 and stimulus.codes.max() < 512
    assert stimulus.source.startswith("scenario default (hash ") and "window rows 0, 118, 237 of 238" in stimulus.source
    assert 0.02 < stimulus.edge_share < 0.5 and 0.02 < stimulus.frame_edge_share < 0.5
    assert len(np.unique(stimulus.codes)) > 20  # a frame's variety of windows, not plain ground
    monkeypatch.setattr(power, "_render_stimulus", lambda *args: pytest.fail("the second call reads the cache"))
    again = power.frame_stimulus(rows=3)
    assert again.key == stimulus.key and again.source == stimulus.source
    assert power.cached_frame_stimulus(rows=4) is None
