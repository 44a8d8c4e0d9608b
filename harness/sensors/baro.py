"""Barometric altimeter: the true height plus a slow Gauss-Markov bias and white noise.

``alt_m = h_true + bias + noise``: the height is above the flat terrain (= ellipsoid height,
as in the truth); the bias (weather and temperature drift of the pressure altitude) is a
first-order Gauss-Markov process started from its stationary distribution, discretised exactly;
the noise is white. Samples at ``t0 + k / rate_hz``, truth height linearly interpolated.
Random streams: ``baro.bias``, ``baro.noise``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from harness.flight.trajectory import Trajectory
from harness.rng import generator
from harness.sensors.gauss_markov import gauss_markov

__all__ = ["BaroData", "simulate_baro"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BaroData:
    """Barometric heights (m) at ``t_s`` with the true bias behind them and the model's parameters."""

    t_s: FloatArray
    alt_m: FloatArray
    bias_m: FloatArray
    noise_m: float
    bias_sigma_m: float
    bias_tau_s: float

    @property
    def total_sigma_m(self) -> float:
        """Standard deviation of one reading's error (noise and bias together), m."""
        return math.hypot(self.noise_m, self.bias_sigma_m)


def simulate_baro(
    trajectory: Trajectory,
    rate_hz: float = 25.0,
    noise_m: float = 0.5,
    bias_sigma_m: float = 2.0,
    bias_tau_s: float = 300.0,
    *,
    seed: int,
) -> BaroData:
    """Barometer readings over the trajectory (defaults: MS5611-class noise, metres of slow drift)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate_hz must be a positive number of Hz, got {rate_hz!r}")
    dt = 1.0 / rate_hz
    n = int(math.floor(trajectory.duration_s * rate_hz + 1e-9)) + 1
    t = np.asarray(float(trajectory.t_s[0]) + np.arange(n) * dt, dtype=np.float64)
    h = np.interp(t, trajectory.t_s, trajectory.alt_m)
    bias = gauss_markov(generator(seed, "baro.bias"), n, 1, bias_sigma_m, bias_tau_s, dt)[:, 0]
    noise = generator(seed, "baro.noise").standard_normal(n) * noise_m
    return BaroData(t, h + bias + noise, bias, noise_m, bias_sigma_m, bias_tau_s)
