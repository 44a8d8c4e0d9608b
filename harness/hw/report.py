"""The hardware table: each architecture's cycles, clock, latency per camera frame, FPGA area, and the
navigation error it leads to in a scenario (``harness hardware`` writes ``results/hardware.md``)."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from harness.eval.report import RunErrors, run_errors
from harness.eval.tables import Table
from harness.hw.power import cached_toggle_activity
from harness.hw.synth import AreaReport, literal_area, synthesize
from harness.hw.timing import ARCHITECTURES
from harness.io.results import versions_note
from harness.mission import (
    MissionResult,
    Progress,
    measured_cycles_per_window,
    measured_frame_cycles,
    run_mission,
    scenario_model,
)
from harness.scenario import Scenario, load_scenario
from harness.sensors.camera import CameraModel
from harness.vision.edges.rtl import DPR_DETECTOR, detector_name

__all__ = ["hardware_markdown", "hardware_table"]


# (timing.clock, timing.processor) -> the rows' label suffix: the classifier alone at the paper's clocks and
# at ours, then at the paper's with the Cortex-A9 stages around it
_FLIGHTS = {("paper", "none"): "", ("estimate", "none"): ", our clock", ("paper", "cortex-a9"): ", with A9 stages"}
_COLUMNS = (
    "architecture",
    "cycles/window",
    "timing model",
    "latency per frame (ms)",
    "frames processed / dropped",
    "reconfigurations",
    "fixes used",
    "fix age at use, median (s)",
    "LUTs",
    "FFs",
    "DSP48",
    "energy per frame at the paper's energy per cycle (mJ)",
    "energy per flight (mJ)",
    "energy per frame, our estimate from net toggles (mJ)",
    "RMS error (m)",
    "RMS error in outage (m)",
)


_CORES = [
    *((arch, False) for arch in ARCHITECTURES.values()),
    *((arch, True) for arch in ARCHITECTURES.values() if arch.neurons),
]  # (architecture, paper-literal datapath): the binary cores, then the paper-literal ones


def hardware_table(scenario_path: str | Path, progress: Progress | None = None) -> tuple[Table, str]:
    """Fly the scenario with every rtl-* pipeline (binary and paper-literal) and the DPR core (on the latency
    budgets, then again on the energy budgets): the classifier alone at the paper's clocks and at our
    estimated ones (``timing.clock``), then at the paper's clocks with the processor stages
    (``timing.processor``); return the table and the scenario's description."""
    base = load_scenario(scenario_path)
    names = [*(detector_name(arch, literal) for arch, literal in _CORES), DPR_DETECTOR]
    rows = []
    for (clock, processor), suffix in _FLIGHTS.items():
        timing = {"clock": clock, "processor": processor}
        scenario = base.with_overrides({"pipelines": {"compare": names}, "timing": timing})
        rows += _architecture_rows(scenario, run_mission(scenario, progress), suffix)
        # the DPR core again, its policy on the scenario's energy budgets instead
        energy = scenario.with_overrides({"pipelines": {"compare": [DPR_DETECTOR]}, "dpr": {"budget": "energy"}})
        run = {e.run.name.split("/")[0]: e for e in run_errors(run_mission(energy, progress))}[DPR_DETECTOR]
        rows.append(_dpr_row(energy, run, f" (energy budget){suffix}"))
    return Table.build(_COLUMNS, rows), f"`{scenario_path}` (hash {base.content_hash()}, seed {base.seed})"


def _area(arch: str, literal: bool) -> AreaReport:
    """The synthesis of ``arch``'s binary core, or of its loadable paper-literal datapath (cached)."""
    return literal_area(arch) if literal else synthesize(arch)


def _architecture_rows(scenario: Scenario, result: MissionResult, suffix: str) -> list[tuple[str, ...]]:
    """One row per core (binary, then paper-literal), and one for the DPR core, of a mission flown with all."""
    by_name = {e.run.name.split("/")[0]: e for e in run_errors(result)}
    camera = CameraModel.from_config(scenario.camera)
    tokens = camera.width_px * camera.height_px  # window tokens per frame through the streaming wrapper
    model = scenario_model(scenario)
    dpr = scenario.timing.dpr
    rows: list[tuple[str, ...]] = []
    for arch, literal in _CORES:
        e = by_name[detector_name(arch, literal)]
        cycles = measured_cycles_per_window(arch.id, model, literal)
        frame_cycles, _ = measured_frame_cycles(arch.id, model, camera, literal)
        processed = [d for d in e.run.decisions if not d.reason.startswith("core busy")]
        frame_j = _paper_frame_energy_j(arch.id, frame_cycles, dpr, with_run_time=dpr)
        energy = None if frame_j is None else [frame_j] * len(processed)
        held = [arch.id] * len(processed)
        label = f"{arch.id}{' literal' if literal else ''}{suffix}"
        area = [_area(arch.id, literal)]
        rows.append(_row(label, str(cycles), e, e.run.latency_s, "-", energy, area, held, tokens, literal))
    rows.append(_dpr_row(scenario, by_name[DPR_DETECTOR], suffix))
    return rows


def _dpr_row(scenario: Scenario, e: RunErrors, suffix: str) -> tuple[str, ...]:
    """The row of the DPR core's run ``e`` in a mission of ``scenario``."""
    camera = CameraModel.from_config(scenario.camera)
    tokens = camera.width_px * camera.height_px
    model = scenario_model(scenario)
    schedule = e.run.dpr
    assert schedule is not None  # the rtl-dpr run keeps its core's schedule
    held = [a for a in schedule.architecture if a]
    candidates = scenario.dpr.candidates
    dpr_cycles: dict[str, int] = {name: measured_cycles_per_window(name, model, literal=True) for name in candidates}
    dpr_frame: dict[str, int] = {
        name: measured_frame_cycles(name, model, camera, literal=True)[0] for name in candidates
    }
    # at the paper's period and power with DPR (both given for every DPR candidate)
    energy = [_paper_frame_energy_j(name, dpr_frame[name], True, with_run_time=False) or 0.0 for name in held]
    label = f"DPR literal {' / '.join(candidates)}{suffix}"
    done = schedule.busy_s > 0  # the frames the region processed
    mean_busy = float(np.mean(schedule.busy_s[done] + schedule.processor_s[done])) if held else 0.0
    return _row(
        label,
        " / ".join(str(dpr_cycles[a]) for a in candidates),
        e,
        mean_busy,
        str(schedule.reconfigurations),
        energy,
        [_area(a, literal=True) for a in candidates],
        held,
        tokens,
        literal=True,
    )


def _estimated_frame_energy(held: Sequence[str], tokens: int, literal: bool) -> str:
    """The estimate of :mod:`harness.hw.power` per processed frame, mJ, as a range: the mean over the
    frames, each classified by the architecture ``held`` for it, of ``tokens`` windows; "-" until
    ``harness synth --simulate`` has counted the netlists' toggles (it is read from its cache: the first
    count takes 30 to 60 s per binary netlist, 8 to 10 min per literal one). ``literal``: the loadable
    paper-literal datapath's toggles, its model load left out."""
    if not held or shutil.which("verilator") is None:  # without it no count can have been made
        return "-"
    per_window = {}
    for arch in set(held):
        activity = cached_toggle_activity(arch, literal=literal)
        if activity is None:
            return "-"
        per_window[arch] = activity.energy_per_window_j()
    low = float(np.mean([per_window[a][0] for a in held])) * tokens
    high = float(np.mean([per_window[a][1] for a in held])) * tokens
    return f"{low * 1e3:.3g} to {high * 1e3:.3g}"


def _paper_frame_energy_j(arch: str, cycles_per_frame: int, dpr: bool, *, with_run_time: bool) -> float | None:
    """Energy of one frame (J) at the paper's energy per clock cycle of ``arch`` (its power x its period,
    with or without DPR), whatever clock the row flies at, over the frame's cycles and, ``with_run_time``,
    the paper's DPR run time (a static design in its DPR configuration; a DPR core's reconfigurations are
    counted apart); None where the paper gives no power."""
    spec = ARCHITECTURES[arch]
    power_w = spec.paper_power_w(dpr)
    if power_w is None:
        return None
    return power_w * spec.frame_latency_s(cycles_per_frame, clock_ns=spec.clock_ns(dpr), dpr=with_run_time)


def _row(
    label: str,
    cycles: str,
    e: RunErrors,
    latency_s: float,
    reconfigurations: str,
    energy_j: list[float] | None,
    areas: Sequence[AreaReport],
    held: Sequence[str],
    tokens: int,
    literal: bool = False,
) -> tuple[str, ...]:
    """A table row: ``latency_s`` per frame (s), ``energy_j`` per processed frame (J; None: no figure),
    the area of the largest of ``areas`` (a reconfigurable region must hold each); ``held`` the
    architecture of each processed frame (of ``tokens`` windows; ``literal``: paper-literal datapaths),
    for the energy estimate."""
    dropped = sum(d.reason.startswith("core busy") for d in e.run.decisions)
    ages = [u.t_arrival_s - u.t_capture_s for u in e.run.solution.updates if u.kind == "vision" and u.accepted]
    area = max(areas, key=lambda r: r.luts)
    outage = e.phase == "outage"
    return (
        label,
        cycles,
        e.run.timing.split(": ", 1)[-1] if e.run.dpr is None else e.run.timing,
        f"{latency_s * 1e3:.3f}",
        f"{len(e.run.decisions) - dropped} / {dropped}",
        reconfigurations,
        str(sum(d.used for d in e.run.decisions)),
        f"{np.median(ages):.3f}" if ages else "-",
        str(area.luts),
        str(area.ffs),
        str(area.dsp48),
        "-" if not energy_j else f"{np.mean(energy_j) * 1e3:.3f}",
        "-" if energy_j is None else f"{np.sum(energy_j) * 1e3:.1f}",
        _estimated_frame_energy(held, tokens, literal),
        f"{np.sqrt(np.mean(e.error_m**2)):.2f}",
        f"{np.sqrt(np.mean(e.error_m[outage] ** 2)):.2f}" if outage.any() else "-",
    )


def hardware_markdown(scenario_ref: str, progress: Progress | None = None) -> tuple[Table, str]:
    """Fly ``scenario_ref`` with every rtl-* pipeline; the table and the page ``results/hardware.md``."""
    table, where = hardware_table(scenario_ref, progress)
    scenario = load_scenario(scenario_ref)
    policy, dpr = scenario.timing.busy_core, scenario.dpr
    page = (
        f"# Hardware architectures in the navigation loop\n\nScenario {where}. Regenerate with "
        f"`harness hardware {scenario_ref}`. Two datapath families: the binary cores (rows N1, N3, N9: "
        "`svm_core`, XOR + popcount + a 10-entry EXP table; ROM: `svm_rom`, the 512-entry truth table) and the "
        'paper-literal datapath (rows "literal": `svm_literal`, per dimension an 18-bit subtract and square, an '
        "adder tree, an EXP table over the summed distance, the alpha multiply; the model written through its "
        "write port, loadable at run time). With the shipped model both classify the 512 windows alike, so they "
        "see the same edges; they differ in cycles, clock, area and energy. Latency = cycles per frame x clock "
        "period. A binary core's cycles per frame are measured: one camera-sized frame through the streaming "
        "wrapper `edge_stream` (`ghdl synth` to Verilog, simulated by Verilator, `harness.hw.frame_timing`), "
        "which sends every one of the W x H pixels through the core as a window token, border pixels "
        "included, plus W + 3 cycles of fill. A paper-literal core has no wrapper of its own: its frame is those "
        "W x H tokens x its cycles per window plus the same fill. Cycles per window (column 2) are measured by "
        "the GHDL cosimulation of each core on the 512 windows back to back (`harness.hw.cosim.characterise`); "
        "the tests check both against the formulas of `harness/hw/timing.py` and `harness/hw/literal_model.py`. "
        "The rows without a suffix and those at our clock count the classifier only, as the paper's latencies "
        'do; the rows "with A9 stages" add the processor stages around it (orthorectification, gray, Otsu and '
        "correlation on the ZYNQ's Cortex-A9, `timing.processor`, `harness/hw/processor.py`): their seconds "
        "measured on a reference machine with the harness's own code, times a factor calibrated on the one "
        "public software figure for the Z-7020's Cortex-A9 found (Xilinx's PYNQ-Z1 notebook: OpenCV `remap` of "
        "1920 x 1080 gray frames at 1.285 frames/s, HDMI frame reads and writes included, so an upper bound), "
        "each frame charged for its own work: the pixels of its orthorectified template and the points of the "
        "DFTs that searched it (a wider search, when the prediction is less certain, keeps the core busy longer); "
        "their latency is the mean over the frames processed, and the timing-model column gives a nominal "
        "frame's stages (nadir, searched at the prediction's floor). "
        "Each pipeline has one core "
        f'(`timing.busy_core` = "{policy}"; with "drop" a frame captured while the core is still busy with '
        'the previous one is dropped, with "queue" it waits). Area from `harness synth` (Yosys synth_xilinx, '
        "xc7). "
        "Each architecture flies twice: at the paper's clock periods (rows N1, N3, N9: 100, 50 and 50 ns; ROM "
        '10 ns), and at ours (rows "our clock", `timing.clock = "estimate"`: the netlist\'s cells-only critical '
        "path x a routing factor of its netlist, the loadable one for the paper-literal rows, `results/hw_area.md`); "
        "the timing-model column gives the period. Energy = the "
        "paper's power for that architecture (its results table: N1 5 mW, N3 19 mW, N9 7 mW without DPR; 7, 9 and "
        "4 mW with) x its clock period x our cycles per frame, i.e. the paper's energy per clock cycle, whatever "
        "clock the row flies at (dynamic power, proportional to the clock), x the frames processed for the flight. "
        "It is the paper's figure for its own design applied to our cycle counts, not a power estimate of ours; "
        "the ROM has no paper figure. The estimate column is ours, first-order: each netlist's net toggles per "
        "window of a real camera frame (Verilator's toggle coverage of its netlist simulation on eight rows of "
        "windows of this scenario's middle frame) x an energy per toggle calibrated on the paper's power at "
        "Vivado's default toggle rate, a range (`harness/hw/power.py`, `results/hw_area.md`), read from the "
        'counts `harness synth --simulate` made ("-" before it has run); for the paper-literal rows on the '
        "loadable netlist the pipelines fly, its model load left out (counted apart in `results/hw_area.md`).\n\n"
        "The DPR rows are one reconfigurable region (`rtl-dpr`, `[dpr]` of the scenario, `harness/hw/dpr.py`) "
        "holding one of the paper-literal candidates at a time, chosen per frame like the paper's Sel_NeuronMode: the "
        "lowest-power candidate (the paper's power with DPR) whose classifier latency (with A9 stages: plus a "
        "nominal frame's processor seconds; each frame then takes its own) fits the frame's budget "
        "(one while GNSS positions arrive, a tighter one when none came in the last second), else the fastest; "
        "at the paper's clock periods with DPR (N1 50 ns, N3 120 ns, N9 100 ns) or ours. A switch first loads "
        "the partial bitstream through the configuration port (the region's share of the XC7Z020 bitstream, or "
        "the paper's sizes; 400 MB/s), during which the core classifies nothing. Latency = the mean over the "
        "frames processed; area = the largest candidate's; energy = each frame's architecture's power with "
        'DPR x its period with DPR x its cycles. The rows "(energy budget)" fly the same region with '
        '`dpr.budget = "energy"`: per frame the fastest candidate whose classifier energy (its power with DPR x '
        f"its classifier seconds) fits the frame's energy budget ({dpr.energy_budget_mj:g} mJ while GNSS positions "
        f"arrive, {dpr.energy_budget_denied_mj:g} mJ without), else the one of least energy; the processor's "
        "energy is not modelled. `results/paper_hardware_arithmetic.md` says why the paper's "
        "own DPR figures cannot be used as they stand.\n\n"
        f"{versions_note()}\n\n{table.to_markdown()}"
    )
    return table, page
