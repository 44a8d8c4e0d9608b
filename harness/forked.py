"""Independent tasks of one run on forked worker processes, with their progress shown in the parent.

The navigation runs of a mission (INS only, INS + GNSS, one per compared pipeline) share the flight,
the frames and the sensor records and are independent after them. :func:`run_tasks` runs such tasks
in ``workers`` processes forked from the caller, so the shared inputs reach them by copy-on-write
instead of being pickled; only each task's result travels back. The results come back in task order
and each task computes exactly what it computes in one process, so the numbers do not depend on the
worker count. Forking needs a POSIX system; elsewhere, or with one worker, the tasks run in turn in
this process.
"""

from __future__ import annotations

import multiprocessing
import queue
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

__all__ = ["Report", "Task", "can_fork", "run_tasks"]

T = TypeVar("T")
Report = Callable[[str, float, float], None]  # (stage label, units done, units in total)
Task = Callable[[Report | None], T]  # gets a progress sink (or None) and returns a picklable result

_TASKS: Sequence[Task[Any]] = ()  # set in the parent just before forking, read by the children
_QUEUE: Any = None


def _child(index: int) -> Any:
    sink = _QUEUE
    report: Report | None = None if sink is None else (lambda stage, done, total: sink.put((stage, done, total)))
    return _TASKS[index](report)


def _as_worker() -> None:
    """Run first in each forked worker: the default SIGTERM action (the pool ends its workers with
    SIGTERM) and Ctrl-C ignored (the parent handles it and ends the pool). A worker must not inherit
    the command line's SIGTERM handler, which raises KeyboardInterrupt: an idle worker then printed a
    traceback when the pool ended, and one whose signal arrived just before it blocked on the task
    queue's lock never ended, so the parent waited for it forever (session 14's CI timeout)."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def can_fork() -> bool:
    """Whether worker processes can be forked here (POSIX; not on Windows)."""
    return sys.platform != "win32" and "fork" in multiprocessing.get_all_start_methods()


def run_tasks(tasks: Sequence[Task[T]], workers: int, progress: Report | None = None) -> list[T]:
    """Each task's result, in task order, computed on up to ``workers`` forked processes (one: here).

    A task's progress reports reach ``progress`` in this process. An exception in a task is raised
    here, after the other workers are stopped."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers == 1 or len(tasks) < 2 or not can_fork():
        return [task(progress) for task in tasks]
    global _TASKS, _QUEUE
    context = multiprocessing.get_context("fork")
    _TASKS, _QUEUE = tasks, (context.Queue() if progress is not None else None)
    try:
        with context.Pool(min(workers, len(tasks)), initializer=_as_worker) as pool:
            pending = [pool.apply_async(_child, (i,)) for i in range(len(tasks))]
            while not all(p.ready() for p in pending):
                _drain(_QUEUE, progress, timeout_s=0.2)
            _drain(_QUEUE, progress, timeout_s=0.0)
            return [p.get() for p in pending]
    finally:
        _TASKS, _QUEUE = (), None


def _drain(sink: Any, progress: Report | None, timeout_s: float) -> None:
    """Pass queued progress reports on; wait up to ``timeout_s`` for the first one."""
    if sink is None or progress is None:
        time.sleep(timeout_s)
        return
    try:
        item = sink.get(timeout=timeout_s) if timeout_s > 0.0 else sink.get_nowait()
        while True:
            progress(*item)
            item = sink.get_nowait()
    except queue.Empty:
        return
