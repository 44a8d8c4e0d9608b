"""A first-order estimate of our netlists' dynamic energy: net toggles counted in the netlist
simulation x an energy per net toggle calibrated on the paper's power figures. An estimate, not a
measurement, and labelled so wherever it is shown.

Toggles: every bit of every net of the netlist's top module (the wires between its cells, ports
included, the clock excluded), counted by Verilator's toggle coverage (``--coverage-toggle``) in the
netlist testbench of :mod:`harness.hw.synth`, offered the windows of a real camera frame in the order
a camera streams them (:func:`frame_stimulus`: :data:`STIMULUS_ROWS` whole rows of windows spread over
the default scenario's middle frame, Otsu-binarised as the rtl-* pipelines do; a whole frame would take
Verilator about 14 min on N#1's netlist alone). A loadable paper-literal core's count leaves out its model
load: the same build also runs once stopping after reset and the model's writes (the full run's exact
beginning), and that run's toggles, the load's own (:attr:`ToggleActivity.load_toggles`), are
subtracted net by net.

Energy per toggle: the paper's power for each architecture without DPR (N1 5 mW at 100 ns, N3 19 mW
and N9 7 mW at 50 ns) divided by its clock rate, its nets (LUTs + FFs, one output net each) and
Vivado's default toggle rate for vectorless power analysis, 12.5 % of the nets per cycle (AMD UG904,
"Power Constraints Definition": "Without power constraints, a default 12.5% toggle rate is used"),
assuming the paper's figures are such estimates (it does not say how they were obtained):
``E = P T / (0.125 (LUTs + FFs))``, 2.66, 2.17 and 0.31 pJ. The three disagree by 8.6x (the paper's
N9 draws less than its N3 with 2.6 times its cells), so the estimate is the range they span.

Left out: static power, the clock tree, I/O, what happens inside DSP48 and block-RAM cells (only
their output nets are counted), and each net's real routed capacitance, which only a placed and
routed design would give.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from harness.eval.tables import Table
from harness.geo.source import cache_dir
from harness.hw.synth import (
    LITERAL_TOP,
    N_WINDOWS,
    PAPER_AREA,
    AreaReport,
    NetlistCheck,
    SynthError,
    netlist_check_path,
    run_testbench,
    simulated_design,
)
from harness.hw.timing import ARCHITECTURES
from harness.io.results import write_json_atomic

__all__ = [
    "DEFAULT_TOGGLE_RATE",
    "FRAME_WINDOWS_320X240",
    "STIMULUS_ROWS",
    "FrameStimulus",
    "frame_stimulus",
    "ToggleActivity",
    "cached_toggle_activity",
    "energy_per_toggle_j",
    "energy_section",
    "energy_table",
    "parse_toggle_coverage",
    "toggle_activity",
]

DEFAULT_TOGGLE_RATE = 0.125  # Vivado's vectorless default, per net per clock cycle (UG904)
_TOP_SCOPE = "TOP.tb.dut"  # the design's own nets in the testbench (deeper scopes are cell-model internals)
_CLOCK = "clk_i"


STIMULUS_ROWS = 8  # whole rows of windows of the stimulus frame, spread evenly over it
STIMULUS_SCENARIO = "default"


@dataclass(frozen=True)
class FrameStimulus:
    """The windows a toggle count offers a netlist: pattern indices ``codes`` (N,) in the order offered,
    what they were taken from, and the share of them (and of their whole frame) the model calls edges."""

    codes: np.ndarray
    source: str
    edge_share: float
    frame_edge_share: float

    @property
    def key(self) -> str:
        """A digest of the windows (the toggle counts' cache key)."""
        return hashlib.sha256(np.asarray(self.codes, dtype="<u2").tobytes()).hexdigest()[:12]


def _stimulus_path(scenario_ref: str, rows: int) -> Path:
    from harness.scenario import load_scenario

    scenario = load_scenario(scenario_ref)
    folder = cache_dir() / "synth"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"stimulus-{scenario.name}-{scenario.content_hash()}-{rows}.json"


def cached_frame_stimulus(scenario_ref: str = STIMULUS_SCENARIO, rows: int = STIMULUS_ROWS) -> FrameStimulus | None:
    """The :func:`frame_stimulus` made earlier for this scenario (same contents) and rows, or None."""
    path = _stimulus_path(scenario_ref, rows)
    if not path.is_file():
        return None
    data = json.loads(path.read_text(encoding="utf-8"))
    return FrameStimulus(np.asarray(data.pop("codes"), dtype=np.int64), **data)


def frame_stimulus(scenario_ref: str = STIMULUS_SCENARIO, rows: int = STIMULUS_ROWS) -> FrameStimulus:
    """``rows`` whole rows of 3x3 windows, evenly spread from the first to the last, of the middle valid
    camera frame of the scenario (flown and rendered), gray and Otsu-binarised over the whole frame as the
    rtl-* detectors binarise; each row in raster order, as a camera streams it. Cached by the scenario's
    contents."""
    if (cached := cached_frame_stimulus(scenario_ref, rows)) is not None:
        return cached
    stimulus = _render_stimulus(scenario_ref, rows)
    data = asdict(stimulus) | {"codes": stimulus.codes.tolist()}
    write_json_atomic(_stimulus_path(scenario_ref, rows), data)
    return stimulus


def _truth_table() -> np.ndarray:
    """The shipped model's decision (512,) for each pattern index, bit-true (every core's)."""
    from harness.vision.fixedpoint import FixedPointModel
    from harness.vision.svr import load_model
    from harness.vision.windows import all_patterns

    return np.asarray(FixedPointModel.from_model(load_model()).classify(all_patterns()))


def _render_stimulus(scenario_ref: str, rows: int) -> FrameStimulus:
    from harness.mission import StageClock, fly_and_render
    from harness.scenario import load_scenario
    from harness.vision.preprocess import binarise, to_gray
    from harness.vision.windows import pattern_index, windows_of

    scenario = load_scenario(scenario_ref)
    with fly_and_render(scenario, StageClock()) as sortie:
        shot = [f for f in sortie.frames if f.valid and f.image is not None]
        if not shot:
            raise SynthError(f"scenario {scenario.name}: no valid camera frame to count toggles on")
        frame = shot[len(shot) // 2]
        assert frame.image is not None  # chosen for it
        binary = binarise(to_gray(frame.image))
    height, width = binary.shape
    indices = pattern_index(windows_of(binary)).reshape(height - 2, width - 2)
    chosen = np.unique(np.linspace(0, height - 3, rows).round().astype(int))
    codes = indices[chosen].ravel()
    table = _truth_table()
    source = (
        f"scenario {scenario.name} (hash {scenario.content_hash()}), frame {frame.index} at {frame.t_s:.1f} s, "
        f"{width} x {height}: window rows {', '.join(map(str, chosen))} of {height - 2}, {codes.size} windows"
    )
    return FrameStimulus(codes, source, float(table[codes].mean()), float(table[indices].mean()))


@dataclass(frozen=True)
class ToggleActivity:
    """Net toggles of one netlist classifying ``windows`` windows: ``toggles`` summed over ``net_bits`` bits
    of the top module's nets (clock excluded), in ``cycles`` clock cycles from the first window taken to
    the last result; ``load_toggles`` in the ``load_cycles`` before it (reset, and for a loadable core the
    model's writes)."""

    arch: str
    top: str
    constants: bool
    net_bits: int
    toggles: int
    cycles: int
    windows: int = N_WINDOWS
    load_toggles: int = 0
    load_cycles: int = 0
    stimulus: str = ""

    @property
    def per_window(self) -> float:
        """Toggles per classified window."""
        return self.toggles / self.windows

    @property
    def rate(self) -> float:
        """Toggles per net bit per clock cycle (Vivado's default assumes 0.125)."""
        return self.toggles / (self.net_bits * self.cycles)

    def energy_per_window_j(self) -> tuple[float, float]:
        """The estimate's range of dynamic energy per window, J (see the module doc)."""
        low, high = energy_per_toggle_j()
        return self.per_window * low, self.per_window * high

    def load_energy_j(self) -> tuple[float, float]:
        """The estimate's range of dynamic energy of the model load (reset included), J."""
        low, high = energy_per_toggle_j()
        return self.load_toggles * low, self.load_toggles * high


def energy_per_toggle_j() -> tuple[float, float]:
    """The lowest and highest energy per net toggle (J) of the paper's three architectures (module doc)."""
    figures = []
    for arch, (luts, ffs) in PAPER_AREA.items():
        spec = ARCHITECTURES[arch]
        power_w, period_ns = spec.paper_power_w(), spec.paper_clock_ns
        if power_w is None or period_ns is None:
            raise SynthError(f"{arch}: the paper gives no power or clock period")
        figures.append(power_w * period_ns * 1e-9 / (DEFAULT_TOGGLE_RATE * (luts + ffs)))
    return min(figures), max(figures)


def parse_toggle_coverage(text: str) -> dict[str, int]:
    """Toggles of each net bit (``name[bit]``) in the top module's scope of a Verilator ``coverage.dat``
    (toggle points only; the clock excluded)."""
    toggles: dict[str, int] = {}
    for line in text.splitlines():
        if not line.startswith("C '"):
            continue
        body, count = line.rsplit("' ", 1)
        fields = dict(item.split("\x02", 1) for item in body[3:].split("\x01") if "\x02" in item)
        if fields.get("h") != _TOP_SCOPE or not fields.get("page", "").startswith("v_toggle"):
            continue
        name = fields.get("o", "")
        if name.split("[")[0] != _CLOCK:
            toggles[name] = toggles.get(name, 0) + int(count)
    return toggles


def _activity_path(report: AreaReport, stimulus_key: str) -> Path:
    return netlist_check_path(report, "verilator").with_suffix(f".activity-{stimulus_key}.json")


def _cached(report: AreaReport, stimulus_key: str) -> ToggleActivity | None:
    path = _activity_path(report, stimulus_key)
    return ToggleActivity(**json.loads(path.read_text(encoding="utf-8"))) if path.is_file() else None


def cached_toggle_activity(arch: str, *, literal: bool = False, constants: bool = False) -> ToggleActivity | None:
    """The toggle activity :func:`toggle_activity` counted earlier for the current synthesis on the
    default stimulus (:func:`frame_stimulus`, as made for the current default scenario), or None."""
    stimulus = cached_frame_stimulus()
    return None if stimulus is None else _cached(simulated_design(arch, literal, constants), stimulus.key)


def toggle_activity(
    arch: str,
    *,
    literal: bool = False,
    constants: bool = False,
    stimulus: FrameStimulus | None = None,
    use_cache: bool = True,
) -> ToggleActivity:
    """The toggle activity of ``arch``'s netlist (as :func:`harness.hw.synth.simulate_netlist` simulates
    it: ``literal``, ``constants``) on the windows of ``stimulus`` (by default :func:`frame_stimulus`'s),
    with Verilator, the model load apart; its decisions checked against the truth table; cached beside
    the synthesis."""
    report = simulated_design(arch, literal, constants)
    stimulus = stimulus or frame_stimulus()
    if use_cache and (cached := _cached(report, stimulus.key)) is not None:
        return cached
    run = run_testbench(report, "verilator", coverage=True, codes=stimulus.codes)
    assert run.coverage is not None and run.load_coverage is not None
    counts, load = parse_toggle_coverage(run.coverage), parse_toggle_coverage(run.load_coverage)
    results = run.results()
    taken = run.taken()
    if len(results) != stimulus.codes.size or not counts or not taken:
        raise SynthError(f"{arch} netlist: {len(results)} results of {stimulus.codes.size} windows, {len(counts)} nets")
    truth = _truth_table()[stimulus.codes]
    wrong = int(np.count_nonzero(np.array([r[1] for r in results]) != truth))
    if wrong:
        raise SynthError(f"{arch} netlist: {wrong} of the stimulus' {truth.size} decisions differ from the truth table")
    load_toggles = sum(load.values())
    activity = ToggleActivity(
        arch,
        report.top,
        report.top == LITERAL_TOP and constants,
        net_bits=len(counts),
        toggles=sum(counts.values()) - load_toggles,
        cycles=results[-1][3] - taken[0],
        windows=stimulus.codes.size,
        load_toggles=load_toggles,
        load_cycles=taken[0],
        stimulus=stimulus.source,
    )
    write_json_atomic(_activity_path(report, stimulus.key), asdict(activity))
    return activity


FRAME_WINDOWS_320X240 = 318 * 238  # 3x3 windows of a 320 x 240 frame (the default camera)


def energy_table(activities: Sequence[ToggleActivity], cycles: Mapping[tuple[str, str, bool], int]) -> Table:
    """One row per netlist: its toggle activity and the estimate's energy range per window and per
    320 x 240 frame, of its model load, beside the paper's power x period x our cycles
    (``cycles[(arch, top, constants)]``, per window)."""
    rows = []
    for a in activities:
        per_window = cycles[(a.arch, a.top, a.constants)]
        e_low, e_high = a.energy_per_window_j()
        load_low, load_high = a.load_energy_j()
        spec = ARCHITECTURES[a.arch]
        power_w, period_ns = spec.paper_power_w(), spec.paper_clock_ns
        paper = "-"
        if power_w is not None and period_ns is not None:
            paper = f"{power_w * period_ns * 1e-9 * per_window * FRAME_WINDOWS_320X240 * 1e3:.2f}"
        family = "binary" if a.top != LITERAL_TOP else "paper-literal, constants" if a.constants else "paper-literal"
        rows.append(
            (
                f"{a.arch} ({family})",
                a.net_bits,
                per_window,
                f"{a.per_window:.0f}",
                f"{a.rate:.3f}",
                f"{e_low * 1e9:.3g} to {e_high * 1e9:.3g}",
                f"{e_low * FRAME_WINDOWS_320X240 * 1e3:.3g} to {e_high * FRAME_WINDOWS_320X240 * 1e3:.3g}",
                f"{a.load_cycles}: {load_low * 1e6:.3g} to {load_high * 1e6:.3g}",
                paper,
            )
        )
    return Table.build(
        (
            "netlist",
            "net bits",
            "cycles/window",
            "toggles/window",
            "toggles per net bit per cycle",
            "energy per window, estimate (nJ)",
            "energy per 320x240 frame, estimate (mJ)",
            "reset + model load: cycles, estimate (uJ)",
            "paper's power x period x our cycles, per frame (mJ)",
        ),
        rows,
    )


def energy_section(checks: Sequence[NetlistCheck], activities: Sequence[ToggleActivity]) -> str:
    """The ``results/hw_area.md`` section of the estimate (empty without activities)."""
    if not activities:
        return (
            "\n## Energy estimate\n\nNot measured yet: `harness synth --simulate` counts each netlist's "
            "net toggles (Verilator's toggle coverage; Icarus cannot).\n"
        )
    low, high = energy_per_toggle_j()
    cycles = {(c.arch, c.top, c.constants): c.cycles_per_window for c in checks}
    stimuli = sorted({a.stimulus for a in activities})
    return (
        "\n## Energy estimate\n\n"
        "**A first-order estimate, not a measurement.** Each netlist's net toggles (every bit of every net "
        "between its cells, the clock excluded: Verilator's toggle coverage of the netlist testbench above) "
        f"while it classifies the windows of a real camera frame, {'; '.join(stimuli)}, in raster order as a "
        "camera streams them (the whole frame would take Verilator about 14 min on N1's netlist alone), x an energy "
        "per net toggle calibrated on the paper's own figures: its power at its clock over its LUTs + FFs at "
        "Vivado's default vectorless toggle rate, 12.5 % per net per cycle (AMD UG904, Power Constraints "
        "Definition; the paper does not say how its power was obtained). Its three architectures give "
        f"{low * 1e12:.2f} to {high * 1e12:.2f} pJ per toggle (N9's power is below N3's with 2.6 times its "
        "cells), so each figure below is that range. Left out: static power, the clock tree, I/O, the inside "
        "of DSP48 and block-RAM cells (their output nets only), and each net's routed capacitance. The "
        "paper-literal rows are the loadable cores the rtl-* pipelines fly; their count leaves out the model "
        "load: the same build also runs once stopping after reset and the model's writes, and those "
        "toggles, column 8, are subtracted net by net. The last column is the paper's energy per cycle "
        "applied to our cycles, as `results/hardware.md` uses it.\n\n" + energy_table(activities, cycles).to_markdown()
    )
