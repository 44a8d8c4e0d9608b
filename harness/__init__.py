"""GNSS-denied UAV navigation benchmark harness.

``harness.run("default", seed=3)`` flies a scenario and returns a :class:`RunResult` whose
``navigation``, ``samples`` and ``fixes`` are pandas data frames (imported on first use, so
``import harness`` stays light).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from harness import simd as _simd  # first of all: numpy, OpenCV and OpenBLAS read its switches as they load

_simd.warn_if_pinned_too_late()
_simd.pin_simd()

__version__ = "0.1.0"
__all__ = ["RunResult", "__version__", "run"]

if TYPE_CHECKING:
    from harness.api import RunResult, run


def __getattr__(name: str) -> Any:
    if name in ("run", "RunResult"):
        from harness import api

        return getattr(api, name)
    raise AttributeError(f"module 'harness' has no attribute {name!r}")
