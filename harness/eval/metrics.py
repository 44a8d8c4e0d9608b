"""Errors against truth: visual fixes now; navigation errors per phase as the fusion arrives."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from harness.eval.tables import Table
from harness.geo.frames import EnuFrame
from harness.geo.tile import MapTile
from harness.sensors.camera import CameraFrame
from harness.vision.avl import AvlFix

__all__ = ["fix_errors_m", "FixStats", "fix_stats", "fix_table", "OUTLIER_M"]

OUTLIER_M = 10.0  # an accepted fix further than this from the truth is an outlier


def fix_errors_m(fixes: Sequence[AvlFix], frames: Sequence[CameraFrame], enu: EnuFrame) -> np.ndarray:
    """Horizontal distance (m) of each fix from the true position at its capture time; NaN without a fix."""
    by_index = {f.index: f for f in frames}
    out = np.full(len(fixes), np.nan)
    for i, fix in enumerate(fixes):
        if not np.isfinite(fix.lat_rad):
            continue
        truth = by_index[fix.index].pose
        out[i] = float(
            np.hypot(*(enu.ground_en_m(fix.lat_rad, fix.lon_rad) - enu.ground_en_m(truth.lat_rad, truth.lon_rad)))
        )
    return out


@dataclass(frozen=True)
class FixStats:
    """Visual-fix figures of one pipeline over a set of frames."""

    pipeline: str
    frames: int
    attempted: int  # frames with a valid image
    accepted: int
    outliers: int  # accepted fixes more than OUTLIER_M off
    median_m: float  # over accepted fixes
    p95_m: float
    median_px: float
    latency_ms: float  # median per-frame wall time


def fix_stats(
    pipeline: str, fixes: Sequence[AvlFix], frames: Sequence[CameraFrame], enu: EnuFrame, tile: MapTile
) -> FixStats:
    """Summarise the fixes of one pipeline."""
    errors = fix_errors_m(fixes, frames, enu)
    accepted = np.array([f.accepted for f in fixes], dtype=bool)
    attempted = sum(1 for f in frames if f.valid)
    good = errors[accepted]
    nan = float("nan")
    median = float(np.median(good)) if good.size else nan
    return FixStats(
        pipeline=pipeline,
        frames=len(frames),
        attempted=attempted,
        accepted=int(accepted.sum()),
        outliers=int((good > OUTLIER_M).sum()),
        median_m=median,
        p95_m=float(np.percentile(good, 95)) if good.size else nan,
        median_px=median / tile.gsd_m,
        latency_ms=float(np.median([f.latency_s for f in fixes])) * 1e3 if fixes else nan,
    )


def fix_table(stats: Sequence[FixStats]) -> Table:
    """One row per pipeline: acceptance, outliers and error of the accepted visual fixes."""
    rows = []
    for s in stats:
        share = 100.0 * s.accepted / s.attempted if s.attempted else float("nan")
        outlier_share = 100.0 * s.outliers / s.accepted if s.accepted else float("nan")
        rows.append(
            (
                s.pipeline,
                f"{s.attempted}",
                f"{s.accepted} ({share:.0f}%)",
                f"{s.outliers} ({outlier_share:.1f}%)",
                f"{s.median_m:.2f}",
                f"{s.median_px:.2f}",
                f"{s.p95_m:.2f}",
                f"{s.latency_ms:.1f}",
            )
        )
    return Table.build(
        (
            "pipeline",
            "frames tried",
            "accepted",
            f"outliers >{OUTLIER_M:g} m",
            "median error (m)",
            "median error (px)",
            "p95 error (m)",
            "latency (ms)",
        ),
        rows,
    )


PHASES = ("nominal", "scintillation", "jamming", "spoofing", "outage")
DENIED_PHASES = ("outage", "jamming", "spoofing")  # phases whose end error is reported


def phase_at(times_s: np.ndarray, epoch_t_s: np.ndarray, epoch_phase: Sequence[str]) -> np.ndarray:
    """The GNSS phase in force at each time: that of the latest epoch at or before it (first epoch's before)."""
    idx = np.clip(np.searchsorted(epoch_t_s, times_s, side="right") - 1, 0, len(epoch_t_s) - 1)
    return np.asarray(epoch_phase, dtype=object)[idx]


def denied_spans(times_s: np.ndarray, phases: np.ndarray) -> list[tuple[str, int, int]]:
    """(phase, first index, last index) of each contiguous run of a GNSS-denied phase."""
    spans = []
    start = 0
    for i in range(1, len(phases) + 1):
        if i == len(phases) or phases[i] != phases[start]:
            if phases[start] in DENIED_PHASES:
                spans.append((str(phases[start]), start, i - 1))
            start = i
    return spans


@dataclass(frozen=True)
class ErrorStats:
    """Horizontal error figures (m) over a set of samples."""

    rms: float
    p50: float
    p95: float
    max: float

    @classmethod
    def of(cls, errors: np.ndarray) -> ErrorStats:
        """Figures of ``errors``; NaN when empty."""
        if errors.size == 0:
            nan = float("nan")
            return cls(nan, nan, nan, nan)
        return cls(
            float(np.sqrt(np.mean(errors**2))),
            float(np.percentile(errors, 50)),
            float(np.percentile(errors, 95)),
            float(np.max(errors)),
        )
