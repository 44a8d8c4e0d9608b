"""First-order Gauss-Markov processes: every correlated sensor error (IMU biases, the barometer's
bias, the receiver's pseudorange error budget) is drawn by :func:`gauss_markov`.

The recursion ``y_k = phi y_(k-1) + x_k`` behind it is compiled with numba rather than taken from
``scipy.signal.lfilter``: importing ``scipy.signal`` also imports ``scipy.stats``, ``scipy.interpolate``
and ``scipy.optimize`` (about 2 s of every start of the harness). For this filter ``lfilter([1],
[1, -phi], x)`` performs exactly the same floating-point operations (``y_k = x_k + phi y_(k-1)``, no
fused multiply-add), so the two agree bit for bit (``tests/test_imu.py``).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["first_order_recursion", "gauss_markov"]

FloatArray = NDArray[np.float64]


@numba.njit(cache=True)
def _recurse(x: FloatArray, phi: float) -> FloatArray:  # pragma: no cover - compiled
    y = np.empty_like(x)
    last = np.zeros(x.shape[1])
    for k in range(x.shape[0]):
        for j in range(x.shape[1]):
            last[j] = x[k, j] + phi * last[j]
            y[k, j] = last[j]
    return y


def first_order_recursion(x: FloatArray, phi: float) -> FloatArray:
    """``y`` (n, m) with ``y_k = phi y_(k-1) + x_k`` down axis 0 of ``x`` (n, m), from ``y_0 = x_0``."""
    return np.asarray(_recurse(np.ascontiguousarray(x, dtype=np.float64), float(phi)))


def gauss_markov(rng: np.random.Generator, n: int, ncols: int, sigma: float, tau_s: float, dt_s: float) -> FloatArray:
    """``n`` samples (n, ncols) of a stationary first-order Gauss-Markov process, exact discretisation.

    ``x_0 ~ N(0, sigma^2)``, ``x_k = phi x_{k-1} + sigma sqrt(1 - phi^2) w_k`` with
    ``phi = exp(-dt/tau)``: variance sigma^2 and autocorrelation exp(-|lag|/tau) at any ``dt_s``.
    """
    phi = math.exp(-dt_s / tau_s)
    drive = rng.standard_normal((n, ncols))
    drive[0] *= sigma
    drive[1:] *= sigma * math.sqrt(-math.expm1(-2.0 * dt_s / tau_s))
    return first_order_recursion(drive, phi)
