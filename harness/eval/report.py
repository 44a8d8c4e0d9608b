"""The tables of a run: navigation error per configuration and phase, visual fixes, compute, flight.

Every figure in :func:`navigation_table` is a pure function of the scenario and seed (the
reference tables of ``harness reproduce``); measured wall times live in :func:`compute_table`.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from harness.eval.metrics import (
    PHASES,
    ErrorStats,
    denied_spans,
    fix_errors_m,
    phase_at,
)
from harness.eval.tables import Table
from harness.flight.trajectory import Trajectory
from harness.fusion.strapdown import ned_offset
from harness.geo.frames import EnuFrame
from harness.mission import MissionResult
from harness.navigation import INS_GNSS, NavRun, horizontal_errors_m
from harness.scenario import Scenario
from harness.sensors.camera import rotation_body_to_ned
from harness.vision.integrity import (
    CHI2_2_95,
    WRONG_FIX_PX,
    attitude_offset_ne_m,
    mahalanobis2,
    protection_levels_m,
)

__all__ = [
    "RunErrors",
    "run_errors",
    "navigation_table",
    "fix_outcome_table",
    "outage_verdicts",
    "empty_vision_warning",
    "compute_table",
    "summary_table",
    "legs_table",
]


@dataclass(frozen=True)
class RunErrors:
    """Horizontal error (m) of one run at its output times, with the GNSS phase at each."""

    run: NavRun
    t_s: np.ndarray
    error_m: np.ndarray
    phase: np.ndarray
    fix_error_m: np.ndarray  # per visual fix: distance (m) from the truth (NaN without a position)
    matcher_error_m: np.ndarray  # per visual fix: distance (m) from where a perfect matcher would put it
    fix_mahalanobis2: np.ndarray  # per visual fix: that matcher error's squared Mahalanobis length
    hpl_m: np.ndarray  # 99 % horizontal protection level at the output times

    @property
    def misleading(self) -> np.ndarray:
        """Output epochs where the true horizontal error exceeds the filter's 99 % bound."""
        return np.asarray(self.error_m > self.hpl_m)

    def used(self) -> np.ndarray:
        """Per visual fix: the filter applied it."""
        return np.array([d.used for d in self.run.decisions], dtype=bool)

    def gap_m(self, other: RunErrors, index: int) -> float:
        """Horizontal distance (m) between this run's estimate and ``other``'s at output epoch ``index``
        (the runs share their output times)."""
        a, b = self.run.solution, other.run.solution
        d = ned_offset(a.lat_rad[index], a.lon_rad[index], 0.0, b.lat_rad[index], b.lon_rad[index], 0.0)
        return float(np.hypot(d[0], d[1]))

    def wrong(self) -> np.ndarray:
        """Per visual fix: further than WRONG_FIX_PX matching-grid pixels from where a perfect matcher
        would have put it with the attitude it was given (see :func:`attitude_offset_ne_m`)."""
        return np.asarray(self.matcher_error_m > WRONG_FIX_PX * self.run.grid_gsd_m)


def run_errors(result: MissionResult) -> list[RunErrors]:
    """Errors of every run against the truth."""
    epochs = result.sensors.gnss
    epoch_t = np.array([e.t_s for e in epochs])
    epoch_phase = [e.phase for e in epochs]
    out = []
    for run in result.runs:
        t = run.solution.t_s
        out.append(
            RunErrors(
                run,
                t,
                horizontal_errors_m(run.solution, result.flight.trajectory, result.enu),
                phase_at(t, epoch_t, epoch_phase),
                fix_errors_m(run.fixes, result.frames, result.enu),
                *_matcher_errors(run, result),
                protection_levels_m(run.solution.pos_cov),
            )
        )
    return out


def _matcher_errors(run: NavRun, result: MissionResult) -> tuple[np.ndarray, np.ndarray]:
    """Per visual fix: distance (m) from where a perfect matcher would have put it with the attitude it
    was given, and that error's squared Mahalanobis length under the fix's covariance plus the map's
    registration variance (NaN without a fix)."""
    truth = {f.index: f.pose for f in result.frames}
    registration = np.eye(2) * result.registration_sigma_m**2  # the filter holds it as a state
    distance = np.full(len(run.fixes), np.nan)
    m2 = np.full(len(run.fixes), np.nan)
    for i, (fix, decision) in enumerate(zip(run.fixes, run.decisions, strict=True)):
        if not np.isfinite(fix.lat_rad):
            continue
        pose, used = truth[fix.index], decision.pose_used
        error_true_en = result.enu.ground_en_m(fix.lat_rad, fix.lon_rad) - result.enu.ground_en_m(
            pose.lat_rad, pose.lon_rad
        )
        offset_ne = attitude_offset_ne_m(
            fix.rays_body(result.camera_rays_body),
            rotation_body_to_ned(pose.rpy_rad),
            pose.alt_m,
            rotation_body_to_ned(used.rpy_rad),
            used.alt_m,
        )
        error_en = error_true_en - offset_ne[::-1]  # east/north, as the fix covariance
        distance[i] = float(np.hypot(*error_en))
        m2[i] = mahalanobis2(error_en, fix.covariance_m2 + registration)
    return distance, m2


def _fmt(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:.2f}"


def navigation_table(errors: list[RunErrors]) -> Table:
    """One row per run: error over the flight, per phase, at the end of each denied phase, fixes."""
    reference = errors[0]
    present = [p for p in PHASES if np.any(reference.phase == p)]
    spans = denied_spans(reference.t_s, reference.phase)
    columns = ["pipeline", "fix latency (s)", "RMS (m)", "p50 (m)", "p95 (m)", "max (m)"]
    columns += [f"RMS {p} (m)" for p in present]
    columns += [f"end of {p} at {reference.t_s[last]:.0f} s (m)" for p, _, last in spans]
    columns += ["HPL99 median (m)", "misleading (% of time)"]
    columns += ["fixes tried", "matcher accepted", "used", f"used >{WRONG_FIX_PX:g} px off", "used inside 95 % (%)"]
    rows = []
    for e in errors:
        whole = ErrorStats.of(e.error_m)
        row = [e.run.name, f"{e.run.latency_s:.4f}" if e.run.fixes else "-"]
        row += [_fmt(whole.rms), _fmt(whole.p50), _fmt(whole.p95), _fmt(whole.max)]
        row += [_fmt(ErrorStats.of(e.error_m[e.phase == p]).rms) for p in present]
        row += [_fmt(float(e.error_m[last])) for _, _, last in spans]
        row += [_fmt(float(np.median(e.hpl_m))), f"{100.0 * float(np.mean(e.misleading)):.1f}"]
        if e.run.fixes:
            accepted = np.array([f.accepted for f in e.run.fixes], dtype=bool)
            used = e.used()
            tried = sum(1 for f in e.run.fixes if np.isfinite(f.peak))
            wrong = int((e.wrong() & used).sum())
            inside = int((e.fix_mahalanobis2[used] <= CHI2_2_95).sum())
            row += [str(tried), str(int(accepted.sum())), str(int(used.sum()))]
            row += [f"{wrong} ({_pct(wrong, int(used.sum()))})", _pct(inside, int(used.sum())).rstrip("%")]
        else:
            row += ["-", "-", "-", "-", "-"]
        rows.append(row)
    return Table.build(columns, rows)


def _pct(n: int, d: int) -> str:
    return f"{100.0 * n / d:.1f}%" if d else "-"


def _reason_category(reason: str) -> str:
    """The first reason of a decision, without its figures: 'weak peak (0.03 < 0.05); ...' -> 'weak peak'."""
    return reason.split("; ")[0].split(" (")[0].split(":")[0].strip() or "used"


def fix_outcome_table(errors: list[RunErrors]) -> Table:
    """Per vision run: how many frames ended at each stage and why (skipped frames, matcher rejections,
    separation from the vision-free solution, corroboration, the filter's gate), with the wrong fixes
    (> WRONG_FIX_PX grid px) in each."""
    rows = []
    for e in errors:
        if not e.run.fixes:
            continue
        wrong = e.wrong()
        counts: Counter[tuple[str, str]] = Counter()
        wrong_counts: Counter[tuple[str, str]] = Counter()
        for d, bad in zip(e.run.decisions, wrong, strict=True):
            key = (d.stage, "used" if d.used else _reason_category(d.reason))
            counts[key] += 1
            wrong_counts[key] += int(bad)
        for stage, reason in sorted(counts, key=lambda k: (_STAGES.index(k[0]), k[1])):
            n = counts[stage, reason]
            rows.append((e.run.name, stage, reason, str(n), str(wrong_counts[stage, reason])))
    return Table.build(("pipeline", "decided by", "outcome", "frames", f"of them >{WRONG_FIX_PX:g} px off"), rows)


_STAGES = ("frame", "matcher", "separation", "corroboration", "filter")


def _imu_label(scenario: Scenario) -> str:
    imu = scenario.imu
    if imu.source == "log":
        return f"recorded in the log, resampled to {imu.rate_hz:g} Hz; the filter assumes {imu.grade}"
    return f"{imu.grade}, {imu.rate_hz:g} Hz"


def outage_verdicts(errors: list[RunErrors]) -> list[str]:
    """One sentence per vision run that ends a GNSS-denied span further off than INS + GNSS without vision,
    saying whether its estimate lies inside INS + GNSS's own 99 % horizontal bound there (then the
    vision-free filter itself could not tell the two apart) or beyond it."""
    reference = next((e for e in errors if e.run.name == INS_GNSS), None)
    if reference is None:
        return []
    spans = denied_spans(reference.t_s, reference.phase)
    out = []
    for e in errors:
        if not e.run.fixes:
            continue
        for phase, _, last in spans:
            own, ref = float(e.error_m[last]), float(reference.error_m[last])
            if own > ref:
                gap, bound = e.gap_m(reference, last), float(reference.hpl_m[last])
                where = "inside" if gap <= bound else "beyond"
                out.append(
                    f"**{e.run.name} ends the {phase} at {reference.t_s[last]:.0f} s further off than INS + GNSS "
                    f"without vision: {own:.2f} m against {ref:.2f} m.** Its estimate is {gap:.2f} m from INS + "
                    f"GNSS's, {where} INS + GNSS's own 99 % bound there ({bound:.2f} m)."
                )
    return out


def empty_vision_warning(result: MissionResult) -> str | None:
    """A warning when the run compared vision pipelines but none of them used a single fix (no frame
    was usable: the tile smaller than the footprint, the flight outside the imagery, all frames
    rejected), so every vision row merely repeats INS + GNSS; None otherwise."""
    runs = result.vision_runs
    if not runs or any(d.used for run in runs for d in run.decisions):
        return None
    valid = sum(f.valid for f in result.frames)
    reasons = Counter(f.reason for f in result.frames if not f.valid).most_common(1)
    why = f"; most frames: {reasons[0][0]}" if reasons else ""
    return (
        f"WARNING: no vision pipeline used a single visual fix ({valid} of {len(result.frames)} camera frames "
        f"valid{why}): every vision row equals INS + GNSS and says nothing about the pipelines"
    )


def compute_table(result: MissionResult) -> Table:
    """Measured wall time of each pipeline's own vision computation (varies by machine)."""
    duration = float(result.flight.trajectory.duration_s)
    rows = []
    for run in result.vision_runs:
        per_frame = run.vision_wall_s / max(1, len(run.fixes))
        rows.append(
            (
                run.name,
                run.timing,
                f"{per_frame * 1e3:.2f}",
                f"{duration / run.vision_wall_s:.0f}" if run.vision_wall_s > 0 else "inf",
            )
        )
    return Table.build(("pipeline", "timing model", "measured wall per frame (ms)", "real-time factor"), rows)


def track_length_m(trajectory: Trajectory, enu: EnuFrame) -> float:
    """Length of the flown track, metres (3-D distance along the recorded positions)."""
    pts = enu.from_geodetic(trajectory.lat_rad, trajectory.lon_rad, trajectory.alt_m)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def summary_table(result: MissionResult) -> Table:
    """The flight and frames, one quantity a row."""
    traj = result.flight.trajectory
    frames = result.frames
    legs = result.flight.legs
    worst = max((leg.max_xtrack_m for leg in legs), default=float("nan"))
    rms = float(np.sqrt(np.mean([leg.rms_xtrack_m**2 for leg in legs]))) if legs else float("nan")
    duration = float(traj.duration_s)
    valid_gnss = sum(e.valid for e in result.sensors.gnss)
    rows: list[tuple[str, str]] = [
        ("aircraft", result.flight.aircraft),
        ("flight duration (s)", f"{duration:.1f}"),
        ("track length (km)", f"{track_length_m(traj, result.enu) / 1000.0:.3f}"),
        ("legs flown", str(len(legs))),
        ("cross-track error, worst leg max (m)", f"{worst:.2f}"),
        ("cross-track error, RMS over legs (m)", f"{rms:.2f}"),
        ("truth rate (Hz)", f"{traj.rate_hz():.1f}"),
        ("camera frames rendered", str(len(frames))),
        ("camera frames valid", str(sum(f.valid for f in frames))),
        ("GNSS epochs valid", f"{valid_gnss} of {len(result.sensors.gnss)}"),
        ("IMU", _imu_label(result.scenario)),
    ]
    for reason, count in sorted(Counter(f.reason for f in frames if not f.valid).items()):
        rows.append((f"frames invalid: {reason}", str(count)))
    return Table.build(("quantity", "value"), rows)


def legs_table(result: MissionResult) -> Table:
    """Cross-track error per leg after capture."""
    rows = [
        (
            leg.index + 1,
            f"{np.degrees(leg.start.lat_rad):.5f}, {np.degrees(leg.start.lon_rad):.5f}",
            f"{np.degrees(leg.end.lat_rad):.5f}, {np.degrees(leg.end.lon_rad):.5f}",
            f"{leg.max_xtrack_m:.2f}",
            f"{leg.rms_xtrack_m:.2f}",
        )
        for leg in result.flight.legs
    ]
    return Table.build(("leg", "from (lat, lon deg)", "to (lat, lon deg)", "max xtrack (m)", "rms xtrack (m)"), rows)
