"""``sweep.md``: the statistics of a sweep as Markdown tables, per grid cell; no wall times, no paths,
so the page depends only on the sweep file, the code and the seeds."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import pandas as pd

from harness import __version__
from harness.eval.tables import Table
from harness.io.results import versions_note
from harness.sweep.spec import SweepRun, SweepSpec
from harness.sweep.stats import BOOTSTRAP_SEED, CONFIDENCE, MIN_VERDICT_SEEDS, REFERENCE, RESAMPLES

__all__ = ["sweep_markdown"]


def _m(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.2f}"


def _ci(low: float, high: float) -> str:
    return "-" if not (math.isfinite(low) and math.isfinite(high)) else f"[{low:.2f}, {high:.2f}]"


def _pct(fraction: float) -> str:
    return "-" if not math.isfinite(fraction) else f"{100 * fraction:.1f}"


def _seeds(seeds: Sequence[int]) -> str:
    if list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 2:
        return f"{len(seeds)} seeds ({seeds[0]} to {seeds[-1]})"
    return f"{len(seeds)} seed{'s' if len(seeds) > 1 else ''} ({', '.join(map(str, seeds))})"


def _header(spec: SweepSpec, completed: int, failed: int) -> str:
    overrides = "; ".join(f"`{k} = {json.dumps(v)}`" for k, v in spec.overrides)
    grid = (
        "; grid "
        + " x ".join(f"`{a}` in {list(dict.fromkeys(c[k] for c in spec.cells))}" for k, a in enumerate(spec.axes))
        if spec.axes
        else "; no grid"
    )
    tail = 100 * (1 - CONFIDENCE) / 2
    return (
        f"# Sweep {spec.name}\n\n"
        + (f"{spec.description}\n\n" if spec.description else "")
        + f"Base scenario `{spec.base_ref}`"
        + (f" with {overrides}" if overrides else "")
        + f"{grid}; "
        f"{_seeds(spec.seeds)} per cell: {len(spec.runs)} runs, {completed} complete, {failed} failed. "
        f"harness {__version__}. Regenerate with `harness sweep {spec.path.name}`.\n\n"
        f"Over the seeds of each cell: the mean, median and 95th percentile of the runs' RMS horizontal "
        f"error, each with its {100 * CONFIDENCE:g} % percentile-bootstrap interval ({tail:g}th to "
        f"{100 - tail:g}th percentile of {RESAMPLES} resamples of the seeds with replacement; numpy Generator "
        f"seeded with {BOOTSTRAP_SEED} and the CRC-32 of the cell, pipeline and phase). An interval says how "
        "far the statistic could move with other seeds; it is not the spread of the runs (see the box plot). "
        "Fix acceptance is pooled over the seeds' tried fixes.\n\n"
        f"{versions_note()}\n"
    )


def _phase_table(rows: pd.DataFrame, with_fixes: bool) -> Table:
    columns = [
        "pipeline",
        "seeds",
        "mean (m)",
        "mean 95 % CI",
        "median (m)",
        "median 95 % CI",
        "p95 (m)",
        "p95 95 % CI",
    ]
    if with_fixes:
        columns += ["matcher accepted (%)", "used (%)"]
    body = []
    for r in rows.itertuples():
        row = [r.pipeline, r.seeds, _m(r.mean_m), _ci(r.mean_low_m, r.mean_high_m), _m(r.median_m)]
        row += [_ci(r.median_low_m, r.median_high_m), _m(r.p95_m), _ci(r.p95_low_m, r.p95_high_m)]
        if with_fixes:
            row += [_pct(r.accepted_fraction), _pct(r.used_fraction)]
        body.append(row)
    return Table.build(columns, body)


def _paired_table(rows: pd.DataFrame) -> Table:
    columns = ["a - b", "seeds", "mean difference (m)", "95 % CI (m)", "a wins (%)", "b wins (%)", "verdict"]
    body = [
        [f"{r.a} - {r.b}", r.seeds, _m(r.mean_m), _ci(r.low_m, r.high_m), _pct(r.a_wins), _pct(r.b_wins), r.verdict]
        for r in rows.itertuples()
    ]
    return Table.build(columns, body)


def _ends_table(rows: pd.DataFrame) -> Table:
    columns = ["pipeline", "seeds", "median (m)", "median 95 % CI", f"{REFERENCE} median (m)"]
    columns += [f"ended worse than {REFERENCE}", f"of them beyond {REFERENCE}'s 99 % bound"]
    columns += ["used fixes >3 px off (%)"]
    body = [
        [r.pipeline, r.seeds, _m(r.median_m), _ci(r.low_m, r.high_m), _m(r.reference_m)]
        + [f"{r.worse_seeds} of {r.seeds}", "-" if math.isnan(r.beyond_seeds) else f"{r.beyond_seeds:.0f}"]
        + [_pct(r.wrong_fraction)]
        for r in rows.itertuples()
    ]
    return Table.build(columns, body)


def _failures_table(failures: Sequence[tuple[SweepRun, str]], spec: SweepSpec) -> Table:
    rows = [
        [run.index, spec.cell_label(run.cell), run.seed, run.scenario.content_hash(), error.splitlines()[0]]
        for run, error in failures
    ]
    return Table.build(["run", "cell", "seed", "scenario hash", "error"], rows)


def sweep_markdown(
    spec: SweepSpec,
    summary: pd.DataFrame,
    paired: pd.DataFrame,
    ends: pd.DataFrame,
    failures: Sequence[tuple[SweepRun, str]],
    plots: Sequence[tuple[str, str]],
) -> str:
    """The sweep's page: header, then per cell one table per phase, the outage ends against
    INS + GNSS (``ends``, :func:`~harness.sweep.stats.outage_ends`) and the paired comparisons, the
    failed runs, and the ``plots`` (caption, relative link)."""
    parts = [_header(spec, len(spec.runs) - len(failures), len(failures))]
    for cell in dict.fromkeys(summary["cell"]) if len(summary) else ():
        prefix = f"Cell {cell + 1} ({spec.cell_label(cell)}): " if spec.axes else ""
        if spec.axes:
            parts.append(f"## Cell {cell + 1}: {spec.cell_label(cell)}\n")
        here = summary[summary["cell"] == cell]
        for phase in dict.fromkeys(here["phase"]):
            title = "whole flight" if phase == "all" else f"{phase} phase"
            table = _phase_table(here[here["phase"] == phase], with_fixes=phase == "all")
            parts.append(f"### {prefix}RMS horizontal error, {title}\n\n{table.to_markdown()}")
        cell_ends = ends[ends["cell"] == cell] if len(ends) else ends
        if len(cell_ends):
            parts.append(
                f"### {prefix}Error at the end of the outage, against {REFERENCE}\n\n"
                f"Per seed, the pipeline's horizontal error when GNSS returns, against {REFERENCE} without "
                "vision on the same flight and sensor noise; wrong fixes pooled over the seeds' used fixes. "
                f"A run that ended worse is also counted *beyond* when its estimate lay outside {REFERENCE}'s own "
                f"99 % horizontal bound around {REFERENCE}'s estimate, a difference the vision-free filter's "
                "uncertainty does not cover; inside it, the two ends are within what that filter itself claims.\n\n"
                f"{_ends_table(cell_ends).to_markdown()}"
            )
        pairs = paired[paired["cell"] == cell] if len(paired) else paired
        if len(pairs):
            phase = pairs["phase"].iloc[0]
            parts.append(
                f"### {prefix}Paired differences of RMS error, {phase if phase != 'all' else 'whole flight'}\n\n"
                "Per seed, a's RMS error minus b's on the same flight and sensor noise (common random numbers); "
                "a pipeline is called better only when the interval of the mean difference excludes zero "
                f"(and at least {MIN_VERDICT_SEEDS} seeds were compared).\n\n"
                f"{_paired_table(pairs).to_markdown()}"
            )
    if failures:
        parts.append(f"## Failed runs\n\n{_failures_table(failures, spec).to_markdown()}")
    if plots:
        parts.append("## Plots\n\n" + "\n\n".join(f"![{caption}]({link})" for caption, link in plots) + "\n")
    return "\n".join(parts)
