"""Aiding measurements and what the filter made of them.

A :class:`Measurement` is one observation of a kind the filter models (see :mod:`.ekf` for each
kind's value, covariance frame and Jacobian), referred to its capture time. Its error is the
white part of covariance ``cov`` plus, optionally, correlated terms: ``errors`` lists
:class:`ErrorTerm` s, each a gain times a unit-variance first-order Gauss-Markov process that
is shared, by its key, with every other measurement naming the same key (a GNSS link's
ionospheric error in successive fixes, the barometer's bias in successive readings). The filter
keeps one state per key (:mod:`.error_states`), so such errors are neither averaged down as if
white nor double counted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from harness.sensors.baro import BaroData

__all__ = ["Kind", "KINDS", "DIM", "BARO_BIAS_KEY", "ErrorTerm", "Measurement", "UpdateRecord", "baro_measurements"]

FloatArray = NDArray[np.float64]
Kind = Literal["gnss", "gnss_vel", "baro", "vision"]
KINDS: tuple[str, ...] = get_args(Kind)
DIM = {"gnss": 3, "gnss_vel": 3, "baro": 1, "vision": 2}
"""Measurement dimension per kind."""


@dataclass(frozen=True)
class ErrorTerm:
    """A correlated part of a measurement's error: ``gain * u``, in the measurement's error space.

    ``u`` is a unit-variance first-order Gauss-Markov process of correlation time ``tau_s`` (s),
    named ``key``; ``gain`` (m,) holds its effect per measurement component, in the units and
    frame of the innovation (NED m for ``gnss``, m up for ``baro``).
    """

    key: str
    tau_s: float
    gain: FloatArray

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tau_s) and self.tau_s > 0.0):
            raise ValueError(f"error term {self.key!r} needs a positive correlation time, got {self.tau_s!r}")
        object.__setattr__(self, "gain", np.array(self.gain, dtype=np.float64).reshape(-1))


@dataclass(frozen=True)
class Measurement:
    """One aiding measurement (see :mod:`.ekf` for each kind's value and covariance frames).

    ``t_capture_s``: the instant it describes; ``t_arrival_s``: when it reaches the filter
    (>= capture). ``cov``: the covariance of the white part of its error; ``errors``: its
    correlated parts (:class:`ErrorTerm`, each with an (m,) gain). ``extra``: free-form
    provenance (e.g. the AVL frame index), carried to the log.
    """

    t_capture_s: float
    t_arrival_s: float
    kind: Kind
    value: FloatArray
    cov: FloatArray
    extra: Mapping[str, Any] = field(default_factory=dict)
    errors: tuple[ErrorTerm, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in DIM:
            raise ValueError(f"unknown measurement kind {self.kind!r}; known: {', '.join(KINDS)}")
        m = DIM[self.kind]
        value = np.array(self.value, dtype=np.float64).reshape(-1)
        cov = np.array(self.cov, dtype=np.float64).reshape(m, m) if np.size(self.cov) == m * m else None
        if value.shape != (m,) or cov is None:
            raise ValueError(f"a {self.kind} measurement needs a ({m},) value and ({m}, {m}) covariance")
        if not self.t_arrival_s >= self.t_capture_s:
            raise ValueError(f"arrival {self.t_arrival_s!r} s precedes capture {self.t_capture_s!r} s")
        bad = [e.key for e in self.errors if e.gain.shape != (m,)]
        if bad:
            raise ValueError(f"error terms {', '.join(bad)} of a {self.kind} measurement need ({m},) gains")
        object.__setattr__(self, "value", value)
        object.__setattr__(self, "cov", cov)
        object.__setattr__(self, "errors", tuple(self.errors))


@dataclass(frozen=True)
class UpdateRecord:
    """What became of one measurement: applied at state time ``t_apply_s`` (its capture epoch with
    replay, its arrival otherwise), its NIS and degrees of freedom, and the decision: ``reason`` is
    "accepted", "calibrating" (a vision fix that passed its gate while GNSS was in use, applied to its own
    error states only), "gated" (rejected by the chi-square gate), "reset" (applied after repeated
    rejections, the observed variances inflated), "reacquired" (a vision fix that completed a chain
    of mutually consistent rejected fixes, applied likewise), "estimate separated" (a vision re-acquisition
    refused by the filter's vision guard), "spoofing" (excluded by the monitor)
    or "stale" (older than the replay window; ``nis`` NaN)."""

    t_capture_s: float
    t_arrival_s: float
    t_apply_s: float
    kind: str
    accepted: bool
    nis: float
    dof: int
    reason: str
    extra: Mapping[str, Any]


BARO_BIAS_KEY = "baro.bias"


def baro_measurements(baro: BaroData) -> list[Measurement]:
    """Zero-latency ``baro`` measurements: white noise ``noise_m``, and the sensor's Gauss-Markov bias
    (``bias_sigma_m``, ``bias_tau_s``) as the correlated term ``baro.bias``."""
    var = np.array([[baro.noise_m**2]])
    bias = (ErrorTerm(BARO_BIAS_KEY, baro.bias_tau_s, np.array([baro.bias_sigma_m])),)
    return [
        Measurement(float(t), float(t), "baro", np.array([h]), var, errors=bias)
        for t, h in zip(baro.t_s, baro.alt_m, strict=True)
    ]
