"""Independent tasks on forked workers: results in task order, in other processes, progress passed on."""

from __future__ import annotations

import os

import numpy as np
import pytest

from harness.forked import Report, can_fork, run_tasks

pytestmark = pytest.mark.skipif(not can_fork(), reason="needs fork (POSIX)")

SHARED = np.arange(1_000_000, dtype=np.float64)  # reaches the children by copy-on-write, not pickled


def _task(k: int):
    def task(report: Report | None) -> tuple[int, float, int]:
        for step in range(3):
            if report is not None:
                report(f"task {k}", step + 1, 3)
        return k, float(SHARED[k::7].sum()), os.getpid()

    return task


def test_results_come_back_in_task_order_from_other_processes_and_equal_the_serial_ones() -> None:
    tasks = [_task(k) for k in range(5)]
    serial = run_tasks(tasks, 1)
    forked = run_tasks(tasks, 2)
    assert [r[:2] for r in forked] == [r[:2] for r in serial] == [(k, float(SHARED[k::7].sum())) for k in range(5)]
    assert {r[2] for r in serial} == {os.getpid()}
    assert os.getpid() not in {r[2] for r in forked}
    assert 1 <= len({r[2] for r in forked}) <= 2  # at most the two workers asked for


def test_progress_of_every_task_reaches_the_parent() -> None:
    seen: list[tuple[str, float, float]] = []
    run_tasks([_task(k) for k in range(3)], 2, lambda stage, done, total: seen.append((stage, done, total)))
    for k in range(3):
        assert [s for s in seen if s[0] == f"task {k}"] == [(f"task {k}", step, 3) for step in (1, 2, 3)]


def test_a_failing_task_raises_in_the_parent() -> None:
    def broken(_: Report | None) -> int:
        raise RuntimeError("pipeline exploded")

    with pytest.raises(RuntimeError, match="pipeline exploded"):
        run_tasks([_task(0), broken, _task(1)], 2)


def test_worker_count_must_be_positive() -> None:
    with pytest.raises(ValueError, match="workers must be >= 1"):
        run_tasks([_task(0)], 0)
