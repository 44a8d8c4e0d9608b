"""The Python API: ``harness.run("default", seed=3)`` flies a scenario and returns its results as
data frames, for notebooks. Overrides are validated exactly like a scenario file."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from harness.eval.frames import fixes_frame, gnss_frame, navigation_frame, timeseries_frame, updates_frame
from harness.eval.report import RunErrors, run_errors
from harness.mission import MissionResult, Progress, run_mission
from harness.scenario import Scenario, load_scenario

__all__ = ["RunResult", "run"]


@dataclass(frozen=True)
class RunResult:
    """One flown scenario: the scenario as run, the full mission result, and its tables as data frames
    (see :mod:`harness.eval.frames` for the columns)."""

    scenario: Scenario
    mission: MissionResult = field(repr=False)
    errors: list[RunErrors] = field(repr=False)
    navigation: pd.DataFrame = field(repr=False)  # one row per run
    samples: pd.DataFrame = field(repr=False)  # one row per run and output epoch
    fixes: pd.DataFrame = field(repr=False)  # one row per vision run and camera frame
    updates: pd.DataFrame = field(repr=False)  # one row per run and measurement offered to the filter
    gnss: pd.DataFrame = field(repr=False)  # one row per receiver epoch

    def save(self, results_root: Path | str = "results/runs", *, overwrite: bool = False) -> Path:
        """Write the run folder ``harness run`` writes (tables, plots, run.rrd, manifest); its path."""
        from harness.io.run_folder import write_run
        from harness.resources import SOURCE_ROOT

        return write_run(self.mission, Path(results_root), repo=SOURCE_ROOT, overwrite=overwrite)


def run(
    scenario: str | Path = "default",
    *,
    seed: int | None = None,
    overrides: Mapping[str, Any] | None = None,
    progress: Progress | None = None,
    workers: int = 1,
) -> RunResult:
    """Fly ``scenario`` (a TOML file or a shipped scenario's name) with ``seed`` and ``overrides``
    (nested like the file, e.g. ``{"gnss": {"outages": [{"start_s": 30, "end_s": 90}]}}``) and return
    its results. A bad override raises :class:`~harness.errors.ScenarioError` naming the key.
    ``workers`` > 1 runs the navigation runs on that many forked processes (same results)."""
    loaded = load_scenario(scenario)
    changes = dict(overrides or {})
    if seed is not None:
        changes["seed"] = seed
    if changes:
        loaded = loaded.with_overrides(changes)
    mission = run_mission(loaded, progress, workers)
    errors = run_errors(mission)
    return RunResult(
        loaded,
        mission,
        errors,
        navigation_frame(errors),
        timeseries_frame(errors, mission.flight.trajectory),
        fixes_frame(errors, mission.enu),
        updates_frame(errors),
        gnss_frame(mission.sensors.gnss),
    )
