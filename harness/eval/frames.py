"""The results of a run as tidy pandas data frames (one row per observation, SI units in the
column names), for notebooks, sweeps and the run folder's Parquet files: per-run figures, per-epoch
errors with the filter's sigmas and NEES, per-fix outcomes, per-update NIS, GNSS epochs."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from harness.eval.metrics import PHASES, ErrorStats, denied_spans
from harness.eval.report import RunErrors
from harness.flight.trajectory import Trajectory
from harness.fusion.ekf import navigation_error
from harness.geo.frames import EnuFrame
from harness.navigation import INS_GNSS
from harness.sensors.gnss.receiver import GnssEpoch
from harness.vision.integrity import CHI2_2_95

__all__ = ["fixes_frame", "gnss_frame", "navigation_frame", "timeseries_frame", "updates_frame"]


def navigation_frame(errors: Sequence[RunErrors]) -> pd.DataFrame:
    """One row per run (index ``run``): the figures of the navigation table as numbers (NaN where the
    table prints "-"): errors in metres, fractions in 0..1, counts as integers. At the end of each
    GNSS-denied span also the run's 99 % protection level (``end_<phase>_<n>_hpl99_m``) and the
    horizontal distance of its estimate from INS + GNSS's (``end_<phase>_<n>_gap_m``)."""
    reference = errors[0]
    present = [p for p in PHASES if np.any(reference.phase == p)]
    spans = denied_spans(reference.t_s, reference.phase)
    with_gnss = next((e for e in errors if e.run.name == INS_GNSS), None)
    rows = []
    for e in errors:
        whole = ErrorStats.of(e.error_m)
        row: dict[str, float | int | str] = {
            "run": e.run.name,
            "fix_latency_s": e.run.latency_s if e.run.fixes else np.nan,
            "rms_m": whole.rms,
            "p50_m": whole.p50,
            "p95_m": whole.p95,
            "max_m": whole.max,
        }
        for p in present:
            row[f"rms_{p}_m"] = ErrorStats.of(e.error_m[e.phase == p]).rms
        for n, (p, _, last) in enumerate(spans):
            row[f"end_{p}_{n + 1}_m"] = float(e.error_m[last])
            row[f"end_{p}_{n + 1}_hpl99_m"] = float(e.hpl_m[last])
            row[f"end_{p}_{n + 1}_gap_m"] = e.gap_m(with_gnss, last) if with_gnss is not None else np.nan
        row["hpl99_median_m"] = float(np.median(e.hpl_m))
        row["misleading_fraction"] = float(np.mean(e.misleading))
        used = e.used() if e.run.fixes else np.zeros(0, dtype=bool)
        n_used = int(used.sum())
        row["fixes_tried"] = sum(1 for f in e.run.fixes if np.isfinite(f.peak))
        row["matcher_accepted"] = sum(1 for f in e.run.fixes if f.accepted)
        row["used"] = n_used
        row["used_wrong"] = int((e.wrong() & used).sum()) if e.run.fixes else 0
        inside = int((e.fix_mahalanobis2[used] <= CHI2_2_95).sum()) if e.run.fixes else 0
        row["used_inside_95_fraction"] = inside / n_used if n_used else np.nan
        rows.append(row)
    return pd.DataFrame(rows).set_index("run")


def timeseries_frame(errors: Sequence[RunErrors], truth: Trajectory) -> pd.DataFrame:
    """One row per run and output epoch: ``t_s``, ``run``, ``phase``, the estimate minus the truth
    ``error_north_m`` / ``error_east_m`` / ``error_down_m``, ``error_horizontal_m``, the filter's
    1-sigma ``sigma_north_m`` / ``sigma_east_m`` / ``sigma_down_m``, ``nees_position`` (3 dof), the
    99 % horizontal protection level ``hpl99_m`` and ``misleading`` (true error above it)."""
    parts = []
    for e in errors:
        solution = e.run.solution
        error = -navigation_error(solution, truth)[:, 0:3]  # navigation_error is truth minus estimate
        cov = solution.pos_cov
        nees = np.einsum("ki,ki->k", error, np.linalg.solve(cov, error[..., None])[..., 0])
        parts.append(
            pd.DataFrame(
                {
                    "t_s": e.t_s,
                    "run": e.run.name,
                    "phase": e.phase,
                    "error_north_m": error[:, 0],
                    "error_east_m": error[:, 1],
                    "error_down_m": error[:, 2],
                    "error_horizontal_m": e.error_m,
                    "sigma_north_m": np.sqrt(cov[:, 0, 0]),
                    "sigma_east_m": np.sqrt(cov[:, 1, 1]),
                    "sigma_down_m": np.sqrt(cov[:, 2, 2]),
                    "nees_position": nees,
                    "hpl99_m": e.hpl_m,
                    "misleading": e.misleading,
                }
            )
        )
    return pd.concat(parts, ignore_index=True)


def updates_frame(errors: Sequence[RunErrors]) -> pd.DataFrame:
    """One row per run and measurement offered to the filter: ``run``, ``kind``, ``t_capture_s``,
    ``t_apply_s``, ``accepted``, ``reason``, ``nis`` and its ``dof`` (NaN NIS for stale ones)."""
    rows = [
        {
            "run": e.run.name,
            "kind": u.kind,
            "t_capture_s": u.t_capture_s,
            "t_apply_s": u.t_apply_s,
            "accepted": u.accepted,
            "reason": u.reason,
            "nis": u.nis,
            "dof": u.dof,
        }
        for e in errors
        for u in e.run.solution.updates
    ]
    columns = ["run", "kind", "t_capture_s", "t_apply_s", "accepted", "reason", "nis", "dof"]
    return pd.DataFrame(rows, columns=columns)


def gnss_frame(epochs: Sequence[GnssEpoch]) -> pd.DataFrame:
    """One row per receiver epoch: ``t_s``, ``phase``, ``valid``, ``n_tracked``, ``pdop``, ``hdop``,
    ``cn0_min_dbhz`` / ``cn0_mean_dbhz`` over the tracked links (NaN with none)."""

    def cn0(e: GnssEpoch) -> np.ndarray:
        return np.array([c for c, t in zip(e.cn0_dbhz, e.tracked, strict=True) if t], dtype=float)

    return pd.DataFrame(
        {
            "t_s": [e.t_s for e in epochs],
            "phase": [e.phase for e in epochs],
            "valid": [e.valid for e in epochs],
            "n_tracked": [e.n_tracked for e in epochs],
            "pdop": [e.pdop for e in epochs],
            "hdop": [e.hdop for e in epochs],
            "cn0_min_dbhz": [float(c.min()) if c.size else np.nan for c in map(cn0, epochs)],
            "cn0_mean_dbhz": [float(c.mean()) if c.size else np.nan for c in map(cn0, epochs)],
        }
    )


def fixes_frame(errors: Sequence[RunErrors], enu: EnuFrame | None = None) -> pd.DataFrame:
    """One row per vision run and camera frame: ``run``, ``frame``, ``t_capture_s``, ``stage`` that
    decided, ``used``, ``reason``, ``accepted`` by the matcher, the fix's ENU ``fix_east_m`` /
    ``fix_north_m`` (with ``enu``) and covariance ``cov_ee_m2`` / ``cov_en_m2`` / ``cov_nn_m2``,
    ``peak``, ``peak_ratio``, ``error_m`` (from the truth), ``matcher_error_m``, ``wrong`` (more than
    the wrong-fix threshold in matching-grid pixels), ``mahalanobis2``, ``latency_s`` (the timing
    model's capture-to-filter latency)."""
    parts = []
    for e in errors:
        fixes = e.run.fixes
        if not fixes:
            continue
        if enu is not None:
            en = np.array([enu.ground_en_m(f.lat_rad, f.lon_rad) for f in fixes]).reshape(len(fixes), 2)
        else:
            en = np.full((len(fixes), 2), np.nan)
        cov = np.array([f.covariance_m2 for f in fixes]).reshape(len(fixes), 2, 2)
        parts.append(
            pd.DataFrame(
                {
                    "run": e.run.name,
                    "frame": [f.index for f in fixes],
                    "t_capture_s": [f.t_capture_s for f in fixes],
                    "stage": [d.stage for d in e.run.decisions],
                    "used": e.used(),
                    "reason": [d.reason for d in e.run.decisions],
                    "accepted": [f.accepted for f in fixes],
                    "fix_east_m": en[:, 0],
                    "fix_north_m": en[:, 1],
                    "cov_ee_m2": cov[:, 0, 0],
                    "cov_en_m2": cov[:, 0, 1],
                    "cov_nn_m2": cov[:, 1, 1],
                    "peak": [f.peak for f in fixes],
                    "peak_ratio": [f.peak_ratio for f in fixes],
                    "error_m": e.fix_error_m,
                    "matcher_error_m": e.matcher_error_m,
                    "wrong": e.wrong(),
                    "mahalanobis2": e.fix_mahalanobis2,
                    "latency_s": e.run.latency_s,
                }
            )
        )
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
