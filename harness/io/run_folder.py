"""The results folder of a run: tables, truth, plots, Rerun recording and manifest, written atomically."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from harness.eval.frames import fixes_frame, gnss_frame, navigation_frame, timeseries_frame, updates_frame
from harness.eval.report import (
    RunErrors,
    compute_table,
    empty_vision_warning,
    fix_outcome_table,
    legs_table,
    navigation_table,
    outage_verdicts,
    run_errors,
    summary_table,
)
from harness.flight.trajectory import save_npz
from harness.geo.tile import MapTile
from harness.io.mavlink_out import write_tlog
from harness.io.results import (
    environment,
    free_run_dir,
    staged_dir,
    versions_note,
    write_json_atomic,
    write_text_atomic,
)
from harness.mission import MissionResult
from harness.scenario import Scenario
from harness.sensors.camera import CameraFrame

__all__ = ["write_run", "record_run", "run_tables_markdown"]


def _frames_csv(frames: list[CameraFrame]) -> str:
    lines = ["index,t_s,valid,reason,corner_x_m,corner_y_m"]
    for f in frames:
        xs = " ".join(f"{v:.2f}" for v in f.footprint_crs[:, 0])
        ys = " ".join(f"{v:.2f}" for v in f.footprint_crs[:, 1])
        lines.append(f"{f.index},{f.t_s:.3f},{int(f.valid)},{f.reason},{xs},{ys}")
    return "\n".join(lines) + "\n"


def record_run(result: MissionResult, errors: list[RunErrors], tile: MapTile, path: Path) -> None:
    """The run's Rerun recording: map, truth, vehicle and camera, estimated tracks with their error and
    3-sigma series, GNSS, frames, fixes, events, and the blueprint it opens with."""
    from harness.io.rerun_log import RunRecorder  # rerun is imported only when a recording is written

    scenario = result.scenario
    recorder = RunRecorder(
        path, result.enu, tile, scenario.name, scenario.content_hash(), geo=scenario.map.source == "file"
    )
    try:
        recorder.log_map()
        recorder.log_trajectory("truth", result.flight.trajectory)
        recorder.log_vehicle(result.flight.trajectory, scenario.camera)
        recorder.log_gnss(result.sensors.gnss)
        every = scenario.output.rerun_every
        recorder.log_frames(result.frames, every)
        for e in errors:
            recorder.log_solution(e.run.name, e.run.solution, e.error_m)
            if e.run.fixes:
                recorder.log_fixes(e.run.name, e.run.fixes, e.run.decisions, e.fix_error_m, every)
        recorder.send_blueprint()
    finally:
        recorder.close()


def imagery_note(scenario: Scenario) -> str:
    """One sentence saying what the camera sees, so the easy same-imagery case is never mistaken for real terrain."""
    m = scenario.map
    if m.camera_imagery == "same":
        return (
            "Camera imagery: **the map's own pixels (the easy case)**: it overstates the accuracy on real "
            "terrain, where the camera sees another date or sensor."
        )
    if m.camera_imagery == "other-season":
        return "Camera imagery: the synthetic tile of another season (crops, buildings and sun changed)."
    assert m.camera_path is not None and m.path is not None
    return f"Camera imagery: `{m.camera_path.name}`, another date or sensor than the map `{m.path.name}`."


def run_tables_markdown(result: MissionResult, errors: list[RunErrors]) -> str:
    """The deterministic tables of a run as Markdown (what ``harness reproduce`` commits)."""
    scenario = result.scenario
    verdicts = outage_verdicts(errors)
    empty = empty_vision_warning(result)
    if empty is not None:
        verdicts = [f"**{empty}.**", *verdicts]
    verdict = "\n".join(verdicts) + "\n\n" if verdicts else ""
    return (
        f"# {scenario.name}\n\n{scenario.description}\n\n"
        f"Scenario hash `{scenario.content_hash()}`, seed {scenario.seed}, SVR model `{result.svr_model_hash}`. "
        f"{imagery_note(scenario)}\n\n"
        f"{versions_note()}\n\n"
        f"## Horizontal navigation error\n\n{navigation_table(errors).to_markdown()}\n{verdict}"
        f"## Visual fixes: what became of each frame\n\n{fix_outcome_table(errors).to_markdown()}\n"
        f"## Flight\n\n{summary_table(result).to_markdown()}"
    )


def write_run(
    result: MissionResult,
    results_root: Path,
    *,
    repo: Path,
    overwrite: bool = False,
    plot_formats: Sequence[str] = ("png",),
) -> Path:
    """Write ``<root>/<name>-<hash>`` (or a numbered sibling) and return it.

    ``overwrite`` replaces an existing folder of the same name instead of numbering a new one;
    each plot is written in every one of ``plot_formats`` (see :data:`harness.eval.plots.PLOT_FORMATS`).
    """
    scenario = result.scenario
    stem = scenario.run_stem()
    final = results_root / stem if overwrite else free_run_dir(results_root, stem)
    errors = run_errors(result)
    with staged_dir(final, overwrite=overwrite) as folder:
        compute, legs = compute_table(result), legs_table(result)
        write_text_atomic(
            folder / "table.md",
            run_tables_markdown(result, errors)
            + f"\n## Compute (measured on this machine)\n\n{compute.to_markdown()}"
            + f"\n## Legs\n\n{legs.to_markdown()}",
        )
        navigation_frame(errors).to_csv(folder / "table.csv", na_rep="")
        timeseries_frame(errors, result.flight.trajectory).to_parquet(folder / "timeseries.parquet", index=False)
        fixes_frame(errors, result.enu).to_parquet(folder / "fixes.parquet", index=False)
        updates_frame(errors).to_parquet(folder / "updates.parquet", index=False)
        gnss_frame(result.sensors.gnss).to_parquet(folder / "gnss.parquet", index=False)
        write_text_atomic(folder / "compute.csv", compute.to_csv())
        write_text_atomic(folder / "summary.csv", summary_table(result).to_csv())
        write_text_atomic(folder / "legs.csv", legs.to_csv())
        write_text_atomic(folder / "frames.csv", _frames_csv(result.frames))
        save_npz(result.flight.trajectory, folder / "truth.npz")
        with MapTile.open(result.map_path, result.map_crs) as tile:
            if scenario.output.plots:
                from harness.eval.plots import plot_cdf, plot_errors, plot_gnss, plot_stanford, plot_track

                plots = folder / "plots"
                plots.mkdir()
                with result.clock.stage("plots"):
                    formats = plot_formats
                    plot_track(tile, result.flight.trajectory, result.frames, errors, plots / "track", formats=formats)
                    plot_errors(errors, plots / "error_vs_time", formats=formats)
                    plot_cdf(errors, plots / "error_cdf", formats=formats)
                    plot_gnss(result.sensors.gnss, plots / "gnss", formats=formats)
                    plot_stanford(errors, plots / "stanford", formats=formats)
            if scenario.output.rerun:
                with result.clock.stage("rerun"):
                    record_run(result, errors, tile, folder / "run.rrd")
        with result.clock.stage("telemetry"):
            write_tlog(result, folder / "telemetry.tlog")
        source = scenario.source_path
        tools = ("ghdl",) if any(r.timing.startswith("RTL") for r in result.runs) else ()
        write_json_atomic(
            folder / "manifest.json",
            {
                "scenario": {
                    "name": scenario.name,
                    "hash": scenario.content_hash(),
                    "seed": scenario.seed,
                    "file": str(source) if source else None,
                    "text": source.read_text(encoding="utf-8") if source else None,
                    "normalised": scenario.normalised(),
                },
                "environment": environment(repo, tools),
                "wall_time_s": {k: round(v, 4) for k, v in result.clock.seconds.items()},
                "timing_models": {r.name: {"latency_s": r.latency_s, "model": r.timing} for r in result.vision_runs},
                "rms_error_m": {e.run.name: float(np.sqrt(np.mean(e.error_m**2))) for e in errors},
            },
        )
    return final
