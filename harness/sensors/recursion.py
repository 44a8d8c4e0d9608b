"""The first-order recursion ``y_k = phi y_(k-1) + x_k`` behind every Gauss-Markov error model.

Compiled with numba rather than taken from ``scipy.signal.lfilter``: importing ``scipy.signal`` also
imports ``scipy.stats``, ``scipy.interpolate`` and ``scipy.optimize`` (about 2 s of every start of the
harness). For this filter ``lfilter([1], [1, -phi], x, zi=[phi y_(-1)])`` performs exactly the same
floating-point operations (``y_k = x_k + phi y_(k-1)``, no fused multiply-add), so the two agree bit
for bit (``tests/test_imu.py``).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["first_order_recursion"]

FloatArray = NDArray[np.float64]


@numba.njit(cache=True)
def _recurse(x: FloatArray, phi: float, previous: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    y = np.empty_like(x)
    last = previous.copy()
    for k in range(x.shape[0]):
        for j in range(x.shape[1]):
            last[j] = x[k, j] + phi * last[j]
            y[k, j] = last[j]
    return y


def first_order_recursion(x: FloatArray, phi: float, previous: FloatArray | None = None) -> FloatArray:
    """``y`` (n, m) with ``y_k = phi y_(k-1) + x_k`` down axis 0 of ``x`` (n, m), from ``y_(-1) =
    previous`` (m,) (default 0, so ``y_0 = x_0``)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    start = np.zeros(x.shape[1]) if previous is None else np.asarray(previous, dtype=np.float64).reshape(x.shape[1])
    return np.asarray(_recurse(x, float(phi), start))
