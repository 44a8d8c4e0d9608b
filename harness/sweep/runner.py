"""Run a sweep's scenarios as tasks on Dask distributed, each writing its own run folder.

Each task flies one scenario, writes ``<out>/runs/<name>-<hash>/`` atomically (staged, then renamed)
and a done-marker inside it naming the code version, and returns a small :class:`RunOutcome`.
A folder whose marker names the same scenario hash and code version is complete: a rerun of the
sweep skips it, so an interrupted sweep resumes where it stopped. A worker killed mid-run leaves at
most a hidden staging folder, removed by the next write into the same root; the scheduler gives the
task to another worker. A run that fails for a real reason is returned with its error and the others
go on.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from harness import __version__
from harness.io.results import remove_stale_staging, write_json_atomic
from harness.resources import SOURCE_ROOT
from harness.scenario import Scenario
from harness.sweep.spec import SweepError, SweepSpec

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["DONE_MARKER", "RunOutcome", "RunTask", "code_version", "fly", "is_complete", "run_all"]

DONE_MARKER = "sweep-done.json"
RETRIES = 2  # re-runs of a task whose function raised outside the run (a worker's death is handled by the scheduler)
_CONNECT_TIMEOUT_S = 20.0
_CODE_SUFFIXES = (".py", ".vhd", ".json", ".txt")

# (runs done, runs in total, runs failed); the CLI draws it as a progress bar.
SweepProgress = Callable[[int, int, int], None]


def code_version() -> str:
    """``<version>+<digest>``: the package version and 12 hex digits of SHA-256 over the package's
    code and model files (Python, VHDL, model JSON; the sweep package itself excluded, since it only
    schedules runs), so an edited checkout does not reuse runs of the code before."""
    package = SOURCE_ROOT / "harness"
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*")):
        rel = path.relative_to(package)
        if (
            path.suffix in _CODE_SUFFIXES
            and path.is_file()
            and rel.parts[0] != "sweep"
            and "__pycache__" not in rel.parts
        ):
            digest.update(str(rel).encode() + b"\0" + path.read_bytes() + b"\0")
    return f"{__version__}+{digest.hexdigest()[:12]}"


@dataclass(frozen=True)
class RunTask:
    """What a worker needs to fly one run: its index, scenario, where to write and the code version."""

    index: int
    scenario: Scenario
    runs_root: Path  # absolute, seen by every worker
    code: str

    @property
    def stem(self) -> str:
        """The run folder's name, ``<scenario>-<hash>``."""
        return self.scenario.run_stem()


@dataclass(frozen=True)
class RunOutcome:
    """What a task sends back: the run folder's name, and the error if the run failed."""

    index: int
    folder: str
    error: str | None = None
    reused: bool = False  # the folder was already complete


def is_complete(folder: Path, scenario_hash: str, code: str) -> bool:
    """The run folder exists and its done-marker names this scenario hash and code version."""
    try:
        marker = json.loads((folder / DONE_MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return bool(marker.get("scenario_hash") == scenario_hash and marker.get("code_version") == code)


def fly(task: RunTask) -> RunOutcome:
    """Fly one scenario and write its run folder and done-marker (the Dask task); idempotent.

    The task computes on one thread: :func:`~harness.mission.run_mission` pins OpenCV's and the BLAS's
    pools to one (Dask's nanny also sets ``OMP_NUM_THREADS=1``), which would otherwise take every core
    of the machine in every worker process, and workers sized one per core would contend for them;
    a sweep's run and ``harness run`` of the same scenario and seed compute the same digits."""
    from harness.io.run_folder import write_run
    from harness.mission import run_mission

    scenario, stem = task.scenario, task.stem
    folder = task.runs_root / stem
    if is_complete(folder, scenario.content_hash(), task.code):
        return RunOutcome(task.index, stem, reused=True)
    try:
        result = run_mission(scenario, None)
        write_run(result, task.runs_root, repo=SOURCE_ROOT, overwrite=True)
    except Exception as exc:  # a run that fails for a real reason is recorded; the other runs go on
        return RunOutcome(task.index, stem, error=f"{type(exc).__name__}: {exc}")
    write_json_atomic(folder / DONE_MARKER, {"scenario_hash": scenario.content_hash(), "code_version": task.code})
    return RunOutcome(task.index, stem)


@contextmanager
def _client(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    """A client of the cluster at ``scheduler``, or of a LocalCluster of worker processes (one thread
    each) listening on 127.0.0.1 only, closed on exit."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=_CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        with client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def _addresses(client: Client) -> tuple[str, str | None]:
    """The scheduler's address and its dashboard's, None when it serves no dashboard."""
    info = client.scheduler_info()
    return str(info["address"]), client.dashboard_link if "dashboard" in info.get("services", {}) else None


def run_all(
    spec: SweepSpec,
    runs_root: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    announce: Callable[[str, str | None], None] | None = None,
    progress: SweepProgress | None = None,
) -> list[RunOutcome]:
    """Every run of ``spec`` into ``runs_root`` (complete ones skipped), one outcome per run in the
    combination order. ``announce(scheduler address, dashboard address or None)`` is called once the
    cluster is up; ``progress(done, total, failed)`` after each run."""
    from distributed import as_completed

    runs_root = runs_root.resolve()
    runs_root.mkdir(parents=True, exist_ok=True)
    remove_stale_staging(runs_root)
    code = code_version()
    outcomes: dict[int, RunOutcome] = {}
    pending: list[RunTask] = []
    for run in spec.runs:
        if is_complete(runs_root / run.stem, run.scenario.content_hash(), code):
            outcomes[run.index] = RunOutcome(run.index, run.stem, reused=True)
        else:
            pending.append(RunTask(run.index, run.scenario, runs_root, code))
    total = len(spec.runs)
    failed = 0
    if progress is not None:
        progress(len(outcomes), total, failed)
    if pending:
        with _client(scheduler, workers) as client:
            if announce is not None:
                announce(*_addresses(client))
            futures = {
                client.submit(
                    fly, task, key=f"harness-run-{task.scenario.content_hash()}-{code}", retries=RETRIES
                ): task
                for task in pending
            }
            for future in as_completed(futures):
                task = futures[future]
                try:
                    outcome = future.result()
                except Exception as exc:  # the task never finished (e.g. its workers kept dying)
                    outcome = RunOutcome(task.index, task.stem, error=f"{type(exc).__name__}: {exc}")
                outcomes[task.index] = outcome
                failed += outcome.error is not None
                if progress is not None:
                    progress(len(outcomes), total, failed)
    remove_stale_staging(runs_root)
    return [outcomes[i] for i in range(total)]
