"""``harness reproduce``: regenerate the reference pages in results/, or check them (``--check``).

The pages: one per canonical scenario (``<name>.md`` with its ``-error.png`` and ``-stanford.png``
plots), one per canonical sweep (``sweeps/<name>.md`` with its plots, the run folders kept under
``runs/sweeps/<name>/`` so an interrupted reproduction resumes) and, when every canonical scenario is
asked for, the SVR kernel comparison, the FPGA area, the hardware table and the visual-fix accuracy
table. ``--check`` writes them to a temporary folder
and compares each with the committed page under the tolerances of
:mod:`harness.eval.reference_check` (plots are not compared).
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

from harness.eval.avl_accuracy import accuracy_report
from harness.eval.plots import plot_errors, plot_stanford
from harness.eval.reference_check import Difference, compare_pages
from harness.eval.report import run_errors
from harness.hw.report import hardware_markdown
from harness.hw.synth import area_page
from harness.hw.timing import ARCHITECTURES
from harness.io.results import write_text_atomic
from harness.io.run_folder import run_tables_markdown
from harness.mission import Progress, run_mission
from harness.resources import SCENARIOS_DIR
from harness.scenario import load_scenario
from harness.sweep import load_sweep, run_sweep, write_pages
from harness.vision.svr import TrainingConfig
from harness.vision.training import train_and_export

__all__ = ["ACCURACY_SCENARIOS", "CANONICAL", "CANONICAL_SWEEPS", "HARDWARE_SCENARIO", "check", "reproduce"]

CANONICAL = (
    "default",
    "sjc-evening-bubble",
    "long-outage",
    "jammer-on-route",
    "spoofing-drag",
    "cross-season",
    "cross-date-brandenburg",
    "cross-date-idaho",
    "cross-date-alaska",
    "cross-date-ucayali",
    "cross-date-formello",
    "replay-canberra",
)
ACCURACY_SCENARIOS = (
    "default",
    "cross-date-brandenburg",
    "cross-date-idaho",
    "cross-date-alaska",
    "cross-date-ucayali",
    "cross-date-formello",
)
HARDWARE_SCENARIO = "default"
# outage-imu is a grid (6 cells x 3 seeds, about 40 CPU-minutes).
# The integrity goal on real imagery is read over seeds: one seed's end-of-outage error hangs on
# whether one early fix was accepted (about 40 runs of 1 to 2 CPU-minutes).
CANONICAL_SWEEPS = (
    "default-seeds",
    "outage-imu",
    "cross-date-brandenburg-seeds",
    "cross-date-idaho-seeds",
    "cross-date-alaska-seeds",
    "cross-date-ucayali-seeds",
    "cross-date-formello-seeds",
    "replay-canberra-seeds",
)


def _scenario_pages(
    scenarios: Path, results: Path, names: Sequence[str], progress: Progress | None, workers: int
) -> list[Path]:
    """``<name>.md`` and its two plots for each canonical scenario named, its navigation runs on
    ``workers`` forked processes (the pages do not depend on it)."""
    written = []
    loaded = [load_scenario(scenarios / f"{name}.toml") for name in names]  # all validate before any runs
    for scenario in loaded:
        result = run_mission(scenario, progress, workers)
        errors = run_errors(result)
        path = results / f"{scenario.name}.md"
        command = f"Regenerate with `harness reproduce --only {scenario.name}`.\n\n"
        write_text_atomic(path, run_tables_markdown(result, errors).replace("\n\n", f"\n\n{command}", 1))
        plot_errors(errors, results / f"{scenario.name}-error.png")
        plot_stanford(errors, results / f"{scenario.name}-stanford.png")
        written.append(path)
    return written


def _sweep_pages(results: Path, names: Sequence[str], progress: Progress | None) -> list[Path]:
    """``sweeps/<name>.md`` and ``sweeps/<name>-*.png`` of each shipped sweep named, on a local Dask
    cluster of one worker per CPU; the run folders go to ``runs/sweeps/<name>/`` under ``results``."""
    written = []
    specs = [load_sweep(name) for name in names]  # all validate before any runs
    for spec in specs:
        stage = f"sweep {spec.name}"
        report = None if progress is None else (lambda done, total, failed, s=stage: progress(s, done, total))
        result = run_sweep(spec, results / "runs" / "sweeps" / spec.name, progress=report)
        written.append(
            write_pages(result, results / "sweeps" / f"{spec.name}.md", results / "sweeps", f"{spec.name}-")[0]
        )
    return written


def _ref(scenarios: Path, name: str) -> str:
    """How a page names the scenario: by name when it is a shipped one, else by its file."""
    path = scenarios / f"{name}.toml"
    return name if path.resolve() == (SCENARIOS_DIR / f"{name}.toml").resolve() else str(path)


def _other_pages(scenarios: Path, results: Path, progress: Progress | None) -> list[Path]:
    """svr_kernels.md, hw_area.md, hardware.md and avl_accuracy.md (the model is trained into a
    temporary file: the shipped one is never replaced)."""
    with tempfile.TemporaryDirectory(prefix="svr-model-") as tmp:
        train_and_export(TrainingConfig(), Path(tmp) / "svr_model.json", results / "svr_kernels.md")
    simulator = shutil.which("verilator") is not None or shutil.which("iverilog") is not None
    _, area = area_page(list(ARCHITECTURES), simulate=simulator)
    write_text_atomic(results / "hw_area.md", area)
    _, hardware = hardware_markdown(_ref(scenarios, HARDWARE_SCENARIO), progress)
    write_text_atomic(results / "hardware.md", hardware)
    _, accuracy = accuracy_report([_ref(scenarios, name) for name in ACCURACY_SCENARIOS])
    write_text_atomic(results / "avl_accuracy.md", accuracy)
    return [results / name for name in ("svr_kernels.md", "hw_area.md", "hardware.md", "avl_accuracy.md")]


def reproduce(
    scenarios: Path,
    results: Path,
    names: Sequence[str] = CANONICAL + CANONICAL_SWEEPS,
    progress: Progress | None = None,
    workers: int = 1,
) -> list[Path]:
    """Write the reference page of each named canonical scenario and sweep, and the other reference
    pages too when ``names`` is all of them; return the pages written. A scenario's navigation runs
    use ``workers`` processes; the sweeps always use one Dask worker per CPU."""
    results.mkdir(parents=True, exist_ok=True)
    written = _scenario_pages(scenarios, results, [n for n in names if n in CANONICAL], progress, workers)
    written += _sweep_pages(results, [n for n in names if n in CANONICAL_SWEEPS], progress)
    if set(names) == set(CANONICAL + CANONICAL_SWEEPS):
        written += _other_pages(scenarios, results, progress)
    return written


def check(
    scenarios: Path,
    results: Path,
    names: Sequence[str] = CANONICAL + CANONICAL_SWEEPS,
    progress: Progress | None = None,
    workers: int = 1,
) -> list[Difference]:
    """Regenerate the pages :func:`reproduce` would write (with ``workers``) into a temporary folder and
    compare each with the committed one in ``results``; every difference, within its tolerance or not."""
    found: list[Difference] = []
    with tempfile.TemporaryDirectory(prefix="reproduce-check-") as tmp:
        for page in reproduce(scenarios, Path(tmp), names, progress, workers):
            name = page.relative_to(tmp).as_posix()
            committed = results / name
            if not committed.is_file():
                found.append(Difference(name, "page", "(not committed)", "(regenerated)", "must exist", True))
                continue
            found += compare_pages(name, committed.read_text(encoding="utf-8"), page.read_text(encoding="utf-8"))
    return found
