"""Independent tasks on forked workers: results in task order, in other processes, progress passed on."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from harness.forked import Report, Task, can_fork, run_tasks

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


N_CHATTY = 50


def _chatty(k: int) -> Task[int]:
    def task(report: Report | None) -> int:
        for step in range(N_CHATTY):
            if report is not None:
                report(f"chatty {k} " + "x" * 200_000, step + 1, N_CHATTY)  # long: the feeder thread lags
        return k

    return task


def test_no_report_is_lost_when_a_task_ends_right_after_its_last_one() -> None:
    """A task's result can overtake its last progress reports (they go through the queue's feeder thread):
    the parent waits for each task's end marker, so all reports of each arrive (without it, the last
    ones of a task were dropped now and then: a flaky test_progress_of_every_task_reaches_the_parent)."""
    seen: list[tuple[str, float, float]] = []
    assert run_tasks([_chatty(k) for k in range(4)], 2, lambda *item: seen.append(item)) == [0, 1, 2, 3]
    for k in range(4):
        assert [s[1] for s in seen if s[0].startswith(f"chatty {k} ")] == list(range(1, N_CHATTY + 1))


def test_a_failing_task_raises_in_the_parent() -> None:
    def broken(_: Report | None) -> int:
        raise RuntimeError("pipeline exploded")

    with pytest.raises(RuntimeError, match="pipeline exploded"):
        run_tasks([_task(0), broken, _task(1)], 2)


def test_worker_count_must_be_positive() -> None:
    with pytest.raises(ValueError, match="workers must be >= 1"):
        run_tasks([_task(0)], 0)


def _signal_handlers(_: Report | None) -> tuple[object, object]:
    return signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def test_workers_take_the_default_sigterm_and_ignore_ctrl_c_whatever_the_parent_installed() -> None:
    """The pool ends its workers with SIGTERM; the command line's handler must not reach them."""
    before = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        handlers = run_tasks([_signal_handlers, _signal_handlers], 2)
    finally:
        signal.signal(signal.SIGTERM, before)
    assert handlers == [(signal.SIG_DFL, signal.SIG_IGN)] * 2


ENDING = """
import signal
from harness.forked import run_tasks
def interrupt(signum, frame):
    raise KeyboardInterrupt
signal.signal(signal.SIGTERM, interrupt)  # as harness.cli.main does
for _ in range(20):
    assert run_tasks([lambda report, k=k: k for k in range(4)], 2) == [0, 1, 2, 3]
print("done")
"""


def test_a_pool_under_the_cli_sigterm_handler_ends_cleanly_every_time() -> None:
    """Idle workers ended by the pool: with the handler inherited, they printed a KeyboardInterrupt
    traceback, and now and then one never ended and the parent waited for ever."""
    proc = subprocess.run([sys.executable, "-c", ENDING], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "done", proc.stderr
    assert "Traceback" not in proc.stderr
