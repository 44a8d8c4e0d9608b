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


_END = None  # the stage of the last report of a task: (None, index, 0), after all of its own reports


def _child(index: int) -> Any:
    sink = _QUEUE
    report: Report | None = None if sink is None else (lambda stage, done, total: sink.put((stage, done, total)))
    try:
        return _TASKS[index](report)
    finally:
        if sink is not None:  # a queue's feeder thread sends in order: after this, the task has no report in flight
            sink.put((_END, index, 0))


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
            ended: set[int] = set()
            # a task's result can arrive before its last reports (they travel on the queue's own pipe):
            # wait for its end marker too
            while not all(p.ready() for p in pending) or (progress is not None and len(ended) < len(tasks)):
                ended |= _drain(_QUEUE, progress, timeout_s=0.2)
            return [p.get() for p in pending]
    finally:
        _TASKS, _QUEUE = (), None


def _drain(sink: Any, progress: Report | None, timeout_s: float) -> set[int]:
    """Pass queued progress reports on; wait up to ``timeout_s`` for the first one. Returns the indices
    of the tasks whose end marker came."""
    ended: set[int] = set()
    if sink is None or progress is None:
        time.sleep(timeout_s)
        return ended
    try:
        item = sink.get(timeout=timeout_s)
        while True:
            if item[0] is _END:
                ended.add(int(item[1]))
            else:
                progress(*item)
            item = sink.get_nowait()
    except queue.Empty:
        return ended
