"""Statistics of a sweep over seeds: per grid cell, pipeline and GNSS phase, the mean, median and 95th
percentile of the runs' RMS horizontal error (m) with percentile-bootstrap 95 % intervals, and paired
comparisons of pipelines on common random numbers (each seed flies every pipeline on the same flight
and sensor noise, so per-seed differences cancel what the pipelines share).

The bootstrap resamples seeds with replacement, :data:`RESAMPLES` times, from a numpy Generator seeded
with :data:`BOOTSTRAP_SEED` and the CRC-32 of the statistic's key (cell, pipeline, phase), so each
interval is reproducible and independent of which other pipelines or cells the sweep holds.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from harness.navigation import INS_GNSS, INS_ONLY
from harness.sweep.runner import RunOutcome
from harness.sweep.spec import SweepSpec

__all__ = [
    "BOOTSTRAP_SEED",
    "CONFIDENCE",
    "MIN_VERDICT_SEEDS",
    "REFERENCE",
    "RESAMPLES",
    "bootstrap",
    "comparison_phase",
    "outage_ends",
    "paired_differences",
    "summary_frame",
    "sweep_frame",
]

RESAMPLES = 2000
BOOTSTRAP_SEED = 20240
CONFIDENCE = 0.95
MIN_VERDICT_SEEDS = 6  # with fewer, n seeds all of one sign give a sign-test p = 2^(1-n) above 0.05,
# while the percentile bootstrap (too narrow at small n) would already exclude zero
UNPAIRED = (INS_ONLY,)  # runs left out of the paired comparisons (no contest)
REFERENCE = INS_GNSS  # the run a vision pipeline must not end an outage worse than
_RUN_FIGURES = (
    "fix_latency_s",
    "p50_m",
    "p95_m",
    "max_m",
    "hpl99_median_m",
    "misleading_fraction",
    "fixes_tried",
    "matcher_accepted",
    "used",
    "used_wrong",
)


def sweep_frame(spec: SweepSpec, outcomes: Sequence[RunOutcome], runs_root: Path) -> pd.DataFrame:
    """One row per completed run x pipeline x phase (``all`` and each GNSS phase the run has), in the
    combination order: ``run``, ``cell``, one column per grid axis, ``seed``, ``scenario_hash``,
    ``pipeline``, ``phase``, ``rms_m`` (RMS horizontal error over the phase), ``end_m`` (error at the
    end of the phase's first span, NaN for ``all`` and nominal) with the run's 99 % protection level
    there (``end_hpl99_m``) and its estimate's distance from INS + GNSS's (``end_gap_m``), and the run's
    figures of ``table.csv``."""
    rows: list[dict[str, object]] = []
    for run, outcome in zip(spec.runs, outcomes, strict=True):
        if outcome.error is not None:
            continue
        table = pd.read_csv(runs_root / run.stem / "table.csv", index_col="run")
        phases = ["all"] + [c[4:-2] for c in table.columns if c.startswith("rms_") and c != "rms_m"]
        for pipeline, figures in table.iterrows():
            for phase in phases:
                rows.append(
                    {
                        "run": run.index,
                        "cell": run.cell,
                        **dict(zip(spec.axes, run.values, strict=True)),
                        "seed": run.seed,
                        "scenario_hash": run.scenario.content_hash(),
                        "pipeline": str(pipeline),
                        "phase": phase,
                        "rms_m": float(figures["rms_m" if phase == "all" else f"rms_{phase}_m"]),
                        "end_m": float(figures.get(f"end_{phase}_1_m", np.nan)),
                        "end_hpl99_m": float(figures.get(f"end_{phase}_1_hpl99_m", np.nan)),
                        "end_gap_m": float(figures.get(f"end_{phase}_1_gap_m", np.nan)),
                        **{k: float(figures[k]) for k in _RUN_FIGURES},
                    }
                )
    frame = pd.DataFrame(rows)
    for axis in spec.axes:  # a column mixing text and numbers is stored as text
        if axis in frame and frame[axis].dtype == object and not all(isinstance(v, str) for v in frame[axis]):
            frame[axis] = frame[axis].astype(str)
    return frame


def bootstrap(values: np.ndarray, key: str) -> dict[str, tuple[float, float, float]]:
    """``{"mean" | "median" | "p95": (estimate, low, high)}`` of ``values`` (one per seed) with its
    percentile-bootstrap :data:`CONFIDENCE` interval; the interval is NaN with fewer than two values."""
    x = np.asarray(values, dtype=float)
    estimates: dict[str, Callable[..., Any]] = {
        "mean": np.mean,
        "median": np.median,
        "p95": lambda a, axis=None: np.percentile(a, 95, axis=axis),
    }
    if x.size == 0:
        return {k: (np.nan, np.nan, np.nan) for k in estimates}
    rng = np.random.default_rng([BOOTSTRAP_SEED, zlib.crc32(key.encode("utf-8"))])
    samples = x[rng.integers(0, x.size, size=(RESAMPLES, x.size))]
    tail = 100 * (1 - CONFIDENCE) / 2
    out = {}
    for name, f in estimates.items():
        low, high = np.percentile(f(samples, axis=1), [tail, 100 - tail]) if x.size > 1 else (np.nan, np.nan)
        out[name] = (float(f(x)), float(low), float(high))
    return out


def summary_frame(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per cell x pipeline x phase (in the sweep's order): ``seeds``, ``mean_m`` / ``median_m`` /
    ``p95_m`` of the runs' RMS error with ``*_low_m`` / ``*_high_m`` bounds, and over all the seeds'
    tried fixes the fractions the matcher accepted (``accepted_fraction``) and the filter used
    (``used_fraction``); NaN for runs without vision."""
    rows = []
    for (cell, pipeline, phase), group in frame.groupby(["cell", "pipeline", "phase"], sort=False):
        values = group["rms_m"].dropna().to_numpy()
        row: dict[str, object] = {"cell": cell, "pipeline": pipeline, "phase": phase, "seeds": int(values.size)}
        for name, (estimate, low, high) in bootstrap(values, f"{cell}|{pipeline}|{phase}").items():
            row.update({f"{name}_m": estimate, f"{name}_low_m": low, f"{name}_high_m": high})
        tried = group["fixes_tried"].sum()
        row["accepted_fraction"] = group["matcher_accepted"].sum() / tried if tried > 0 else np.nan
        row["used_fraction"] = group["used"].sum() / tried if tried > 0 else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def comparison_phase(frame: pd.DataFrame) -> str:
    """The phase pipelines are compared on: ``outage`` when the runs have one, else ``all``."""
    return "outage" if (frame["phase"] == "outage").any() else "all"


def paired_differences(frame: pd.DataFrame) -> pd.DataFrame:
    """For each cell and each pair (a, b) of pipelines (not :data:`UNPAIRED`), over the seeds both
    completed: the mean of the per-seed difference a - b of RMS error in :func:`comparison_phase`
    (``mean_m`` with ``low_m`` / ``high_m``), the fraction of seeds each wins (lower error), and the
    ``verdict``: which is better only when the interval excludes zero and at least
    :data:`MIN_VERDICT_SEEDS` seeds were compared."""
    phase = comparison_phase(frame)
    chosen = frame[frame["phase"] == phase]
    rows = []
    for cell, group in chosen.groupby("cell", sort=False):
        by_seed = group.pivot(index="seed", columns="pipeline", values="rms_m")
        names = [p for p in dict.fromkeys(group["pipeline"]) if p not in UNPAIRED]
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                d = (by_seed[a] - by_seed[b]).dropna().to_numpy()
                mean, low, high = bootstrap(d, f"{cell}|{a}|{b}")["mean"]
                if d.size < MIN_VERDICT_SEEDS:
                    verdict = f"too few seeds (< {MIN_VERDICT_SEEDS})"
                else:
                    verdict = f"{b} better" if low > 0 else f"{a} better" if high < 0 else "no difference shown"
                rows.append(
                    {
                        "cell": cell,
                        "a": a,
                        "b": b,
                        "phase": phase,
                        "seeds": int(d.size),
                        "mean_m": mean,
                        "low_m": low,
                        "high_m": high,
                        "a_wins": float(np.mean(d < 0)) if d.size else np.nan,
                        "b_wins": float(np.mean(d > 0)) if d.size else np.nan,
                        "verdict": verdict,
                    }
                )
    return pd.DataFrame(rows)


def outage_ends(frame: pd.DataFrame) -> pd.DataFrame:
    """Per cell and vision pipeline, over the seeds where it and :data:`REFERENCE` both ended the first
    outage: ``seeds``; the median error at the outage's end (``median_m`` with ``low_m`` / ``high_m``)
    and the reference's (``reference_m``); ``worse_seeds``, the seeds on which the pipeline ended it
    further off than the reference, and of them ``beyond_seeds``, those on which its estimate also lay
    beyond the reference's own 99 % horizontal bound (``end_gap_m`` above the reference's
    ``end_hpl99_m``: a difference the vision-free filter itself does not explain; NaN for run folders
    written before those columns existed); and over the seeds' used fixes, pooled, the share more than
    3 grid px off (``wrong_fraction``). Empty when the runs have no outage or no reference run."""
    ends = frame[(frame["phase"] == "outage") & frame["end_m"].notna()]
    rows = []
    for cell, group in ends.groupby("cell", sort=False):
        by_seed = group.pivot(index="seed", columns="pipeline", values="end_m")
        if REFERENCE not in by_seed:
            continue
        gap = group.pivot(index="seed", columns="pipeline", values="end_gap_m")
        bound = group.pivot(index="seed", columns="pipeline", values="end_hpl99_m")[REFERENCE]
        for pipeline in dict.fromkeys(group["pipeline"]):
            if pipeline in (*UNPAIRED, REFERENCE):
                continue
            both = by_seed[[pipeline, REFERENCE]].dropna()
            worse = both.index[both[pipeline] > both[REFERENCE]]
            median, low, high = bootstrap(both[pipeline].to_numpy(), f"{cell}|{pipeline}|end")["median"]
            fixes = group[group["pipeline"] == pipeline]
            used = fixes["used"].sum()
            rows.append(
                {
                    "cell": cell,
                    "pipeline": pipeline,
                    "seeds": len(both),
                    "median_m": median,
                    "low_m": low,
                    "high_m": high,
                    "reference_m": float(both[REFERENCE].median()) if len(both) else np.nan,
                    "worse_seeds": len(worse),
                    "beyond_seeds": _beyond(gap.loc[worse, pipeline], bound.loc[worse]),
                    "wrong_fraction": float(fixes["used_wrong"].sum() / used) if used > 0 else np.nan,
                }
            )
    return pd.DataFrame(rows)


def _beyond(gap_m: pd.Series, bound_m: pd.Series) -> float:
    """How many of the seeds lie beyond the bound; NaN when a run folder predates the two columns."""
    if gap_m.isna().any() or bound_m.isna().any():
        return np.nan
    return float((gap_m > bound_m).sum())
