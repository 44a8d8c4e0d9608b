"""Sweep throughput on Dask: the same small sweep on a local cluster of 1 worker, then of 2, in this
process; prints runs per wall minute and per CPU-minute (CPU of the worker processes, read from
``RUSAGE_CHILDREN`` once the cluster has closed) and the speed-up of 2 workers over 1 (goal >= 1.7x on
a 2-core machine). The peer: the same runs (the same task function) on a plain pool of 2 spawned
processes without Dask, which is what the machine itself gives two processes of this work; Dask's
speed-up is also printed as a share of the pool's. Each measurement starts from an empty sweep folder;
the tile cache is warmed first so none pays for rendering it. Nothing is asserted.
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from harness.eval.tables import Table
from harness.geo.source import open_tiles
from harness.sweep import load_sweep, run_sweep
from harness.sweep.runner import RunTask, code_version, fly

SWEEP = """
name = "bench"
base = "default"
seeds = {{ start = 1, count = {count} }}
[overrides]
pipelines.compare = ["svr-float", "canny"]
output.rerun = false
output.plots = false
"""


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main(count: int) -> None:
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(SWEEP.format(count=count))
        spec = load_sweep(path)
        for run in spec.runs:  # render every seed's tile into the cache, outside the measurement
            open_tiles(run.scenario.map, run.scenario.seed, Path.cwd()).close()
        rows, walls = [], {}
        for workers in (1, 2):
            cpu0, wall0 = _children_cpu_s(), time.perf_counter()
            result = run_sweep(spec, Path(tmp) / f"workers-{workers}", workers=workers)
            wall, cpu = time.perf_counter() - wall0, _children_cpu_s() - cpu0
            assert not result.failures, result.failures
            walls[workers] = wall
            rows.append(_row(f"Dask, {workers}", wall, cpu, count))
        runs_root, code = (Path(tmp) / "pool").resolve(), code_version()
        tasks = [RunTask(run.index, run.scenario, runs_root, code) for run in spec.runs]
        cpu0, wall0 = _children_cpu_s(), time.perf_counter()
        with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
            outcomes = list(pool.map(fly, tasks))
        pool_wall, cpu = time.perf_counter() - wall0, _children_cpu_s() - cpu0
        assert not any(o.error for o in outcomes), outcomes
        rows.append(_row("process pool (no Dask), 2", pool_wall, cpu, count))
    print(f"## Sweep of {count} default runs (svr-float, canny), {os.cpu_count()} CPUs\n")
    columns = ("workers", "wall (s)", "worker CPU (s)", "runs per wall minute", "runs per CPU-minute")
    print(Table.build(columns, rows).to_markdown())
    dask, pool_speedup = walls[1] / walls[2], walls[1] / pool_wall
    print(f"speed-up of 2 workers over 1: {dask:.2f}x (goal >= 1.7x)")
    print(
        f"speed-up of the 2-process pool over 1 Dask worker: {pool_speedup:.2f}x; "
        f"Dask's 2 workers reach {100 * dask / pool_speedup:.0f} % of it"
    )


def _row(workers: str, wall: float, cpu: float, count: int) -> tuple[str, ...]:
    return (workers, f"{wall:.1f}", f"{cpu:.1f}", f"{60 * count / wall:.2f}", f"{60 * count / cpu:.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 4)
