"""A sweep end to end: run every combination on Dask, then write the sweep's folder

``<out>/runs/<name>-<hash>/`` (one run folder each), ``sweep.parquet`` (one row per run x pipeline x
phase), ``sweep.md``, ``plots/*.png`` and ``failures.json``. Every table is sorted by the
combination order, so it is the same whatever the number of workers and the completion order.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from harness.io.results import write_json_atomic, write_text_atomic
from harness.sweep.plots import plot_axis, plot_box, plot_error_cdf
from harness.sweep.report import sweep_markdown
from harness.sweep.runner import RunOutcome, SweepProgress, run_all
from harness.sweep.spec import SweepRun, SweepSpec
from harness.sweep.stats import comparison_phase, outage_ends, paired_differences, summary_frame, sweep_frame

__all__ = ["SweepResult", "run_sweep", "write_pages"]


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: the outcome of every run (combination order) and its statistics."""

    spec: SweepSpec
    out: Path
    outcomes: list[RunOutcome]
    frame: pd.DataFrame  # sweep.parquet
    summary: pd.DataFrame  # per cell x pipeline x phase (harness.sweep.stats.summary_frame)
    paired: pd.DataFrame  # per cell x pair of pipelines (harness.sweep.stats.paired_differences)
    ends: pd.DataFrame  # per cell x vision pipeline (harness.sweep.stats.outage_ends)

    @property
    def runs_root(self) -> Path:
        """The folder holding the run folders."""
        return self.out / "runs"

    @property
    def failures(self) -> list[tuple[SweepRun, str]]:
        """The runs that failed, each with its error."""
        return [(run, o.error) for run, o in zip(self.spec.runs, self.outcomes, strict=True) if o.error is not None]

    @property
    def reused(self) -> int:
        """Runs found complete from an earlier invocation (not flown again)."""
        return sum(o.reused for o in self.outcomes)


def _pooled_errors(result: SweepResult) -> dict[str, np.ndarray]:
    """Horizontal error (m) of every output epoch per pipeline, over all completed runs in order."""
    parts: dict[str, list[np.ndarray]] = {}
    for run, outcome in zip(result.spec.runs, result.outcomes, strict=True):
        if outcome.error is not None:
            continue
        series = pd.read_parquet(
            result.runs_root / run.stem / "timeseries.parquet", columns=["run", "error_horizontal_m"]
        )
        for pipeline, group in series.groupby("run", sort=False):
            parts.setdefault(str(pipeline), []).append(group["error_horizontal_m"].to_numpy())
    return {p: np.concatenate(v) for p, v in parts.items()}


def write_pages(result: SweepResult, page: Path, plot_dir: Path, prefix: str = "") -> list[Path]:
    """Write the Markdown page ``page`` and its PNG plots into ``plot_dir`` (file names start with
    ``prefix``); the page links them relatively. Returns the files written."""
    plot_dir.mkdir(parents=True, exist_ok=True)
    spec, written = result.spec, []
    if len(result.frame):
        phase = comparison_phase(result.frame)
        completed = len(result.outcomes) - len(result.failures)
        written.append(plot_error_cdf(_pooled_errors(result), completed, plot_dir / f"{prefix}error_cdf"))
        written.append(plot_box(result.frame, spec, phase, plot_dir / f"{prefix}rms_{phase}_box"))
        for k, axis in enumerate(spec.axes):
            slug = re.sub(r"[^a-z0-9]+", "_", axis.lower()).strip("_")
            written.append(plot_axis(result.summary, spec, k, phase, plot_dir / f"{prefix}rms_{phase}_vs_{slug}"))
    captions = ["horizontal error CDF, pooled", "RMS error per pipeline, per cell"] + [
        f"against {a}" for a in spec.axes
    ]
    links = [(c, os.path.relpath(p, page.parent)) for c, p in zip(captions, written, strict=False)]
    write_text_atomic(page, sweep_markdown(spec, result.summary, result.paired, result.ends, result.failures, links))
    return [page, *written]


def _write_parquet_atomic(frame: pd.DataFrame, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    frame.to_parquet(tmp, index=False)
    tmp.replace(path)


def run_sweep(
    spec: SweepSpec,
    out: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    announce: Callable[[str, str | None], None] | None = None,
    progress: SweepProgress | None = None,
) -> SweepResult:
    """Run (or resume) ``spec`` into ``out`` on the Dask cluster at ``scheduler``, else on a local one
    of ``workers`` processes (default: one per CPU), and write the sweep's tables, page and plots."""
    outcomes = run_all(spec, out / "runs", scheduler=scheduler, workers=workers, announce=announce, progress=progress)
    frame = sweep_frame(spec, outcomes, out / "runs")
    empty = frame.empty
    summary = pd.DataFrame() if empty else summary_frame(frame)
    paired = pd.DataFrame() if empty else paired_differences(frame)
    ends = pd.DataFrame() if empty else outage_ends(frame)
    result = SweepResult(spec, out, outcomes, frame, summary, paired, ends)
    _write_parquet_atomic(frame, out / "sweep.parquet")
    write_json_atomic(
        out / "failures.json",
        [
            {"run": run.index, "cell": spec.cell_label(run.cell), "seed": run.seed, "folder": run.stem, "error": error}
            for run, error in result.failures
        ],
    )
    write_pages(result, out / "sweep.md", out / "plots")
    return result
