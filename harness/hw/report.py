"""The hardware table: each architecture's cycles, clock, latency per camera frame, FPGA area, and the
navigation error it leads to in a scenario (``harness hardware`` writes ``results/hardware.md``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.eval.report import run_errors
from harness.eval.tables import Table
from harness.hw.synth import synthesize
from harness.hw.timing import ARCHITECTURES
from harness.io.results import versions_note
from harness.mission import Progress, run_mission, scenario_model
from harness.scenario import load_scenario
from harness.vision.edges.rtl import detector_name

__all__ = ["hardware_markdown", "hardware_table"]


def hardware_table(scenario_path: str | Path, progress: Progress | None = None) -> tuple[Table, str]:
    """Fly the scenario with every rtl-* pipeline; return the table and the scenario's description."""
    base = load_scenario(scenario_path)
    names = [detector_name(arch) for arch in ARCHITECTURES.values()]
    scenario = base.with_overrides({"pipelines": {"compare": names}})
    result = run_mission(scenario, progress)
    by_name = {e.run.name.split("/")[0]: e for e in run_errors(result)}
    rows = []
    n_sv = len(scenario_model(scenario).dual_coef)
    for arch in ARCHITECTURES.values():
        e = by_name[detector_name(arch)]
        area = synthesize(arch.id)
        outage = e.phase == "outage"
        dropped = sum(d.reason.startswith("core busy") for d in e.run.decisions)
        ages = [u.t_arrival_s - u.t_capture_s for u in e.run.solution.updates if u.kind == "vision" and u.accepted]
        rows.append(
            (
                arch.id,
                str(arch.cycles_per_window(n_sv)),
                e.run.timing.split(": ", 1)[-1],
                f"{e.run.latency_s * 1e3:.3f}",
                f"{len(e.run.decisions) - dropped} / {dropped}",
                str(sum(d.used for d in e.run.decisions)),
                f"{np.median(ages):.3f}" if ages else "-",
                str(area.luts),
                str(area.ffs),
                str(area.dsp48),
                f"{np.sqrt(np.mean(e.error_m**2)):.2f}",
                f"{np.sqrt(np.mean(e.error_m[outage] ** 2)):.2f}" if outage.any() else "-",
            )
        )
    columns = (
        "architecture",
        "cycles/window",
        "timing model",
        "latency per frame (ms)",
        "frames processed / dropped",
        "fixes used",
        "fix age at use, median (s)",
        "LUTs",
        "FFs",
        "DSP48",
        "RMS error (m)",
        "RMS error in outage (m)",
    )
    return Table.build(columns, rows), f"`{scenario_path}` (hash {scenario.content_hash()}, seed {scenario.seed})"


def hardware_markdown(scenario_ref: str, progress: Progress | None = None) -> tuple[Table, str]:
    """Fly ``scenario_ref`` with every rtl-* pipeline; the table and the page ``results/hardware.md``."""
    table, where = hardware_table(scenario_ref, progress)
    policy = load_scenario(scenario_ref).timing.busy_core
    page = (
        f"# Hardware architectures in the navigation loop\n\nScenario {where}. Regenerate with "
        f"`harness hardware {scenario_ref}`. Latency = cycles per window (the formula of `harness/hw/timing.py`, "
        "which the GHDL cosimulation tests measure exactly) x clock period x windows per camera frame; it counts "
        "the classifier only, not orthorectification, binarisation or correlation. Each pipeline has one core "
        f'(`timing.busy_core` = "{policy}"; with "drop" a frame captured while the core is still busy with '
        'the previous one is dropped, with "queue" it waits). Area from `harness synth` (Yosys synth_xilinx, '
        "xc7).\n\n"
        f"{versions_note()}\n\n{table.to_markdown()}"
    )
    return table, page
