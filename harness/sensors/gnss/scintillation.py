"""Ionospheric scintillation per link: Cornell model, Brazil bubbles, Conker tracking jitter, lock.

* **Cornell Scintillation Model** (Humphreys et al., IEEE JSTSP 3(4), 2009): the complex
  channel factor is ``z = zbar + xi``; ``xi`` is circular complex white Gaussian noise through a
  2nd-order Butterworth low-pass with cutoff ``beta / (sqrt(2) pi tau0)``, generated at
  ``oversample`` sub-samples per output sample and averaged; the Rice K factor follows from
  S4 and the power split makes ``E|z|^2 = 1`` exactly (theoretical filter gain, not a sample
  estimate). S4 may vary in time (bubbles drifting through a link): the same unit field is
  re-weighted sample by sample.
* **Sources** of scintillation give a *vertical* S4 at the ionospheric pierce point (thin
  shell at 350 km); each link sees the slant value ``S4v (sec chi)^0.9`` capped at 1, so the
  number of links affected comes out of geometry. :class:`ScintillationWindow` is uniform in
  space over a time window; :class:`BubbleField` is the Brazil plasma-bubble climatology.
  Overlapping sources act as independent multiplicative screens (``z = z1 z2``), so
  ``1 + S4^2`` multiplies (:func:`combine_s4`).
* **Receiver effects** (Conker et al., Radio Sci. 38(1), 2003): PLL and DLL jitter from the
  mean C/N0 and S4, loss of lock and reacquisition (:func:`track_lock`).

Units: S4 dimensionless, tau0 and times in s, C/N0 in dB-Hz, phase in rad, code in chips or m;
angles in rad; local time in hours since local midnight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BUTTERWORTH_BETA",
    "CSM_RATE_HZ",
    "CSM_OVERSAMPLE",
    "IPP_HEIGHT_M",
    "S4_LOSS_OF_LOCK",
    "PLL_LOSS_OF_LOCK_RAD",
    "CN0_LOSS_OF_LOCK_DBHZ",
    "CN0_LOSS_HOLD_S",
    "CHIP_LENGTH_M",
    "PLL_BN_HZ",
    "PLL_ETA_S",
    "PLL_ORDER",
    "DLL_BN_HZ",
    "DLL_ETA_S",
    "DLL_SPACING_CHIPS",
    "PHASE_T_AT_S4_1_RAD2_HZ",
    "PHASE_SLOPE_P",
    "rice_k",
    "butterworth_cutoff_hz",
    "csm_field",
    "pierce_points",
    "slant_s4",
    "combine_s4",
    "ScintillationSource",
    "ScintillationWindow",
    "BubbleField",
    "pll_thermal_var_rad2",
    "pll_phase_var_rad2",
    "pll_sigma_rad",
    "dll_var_chips2",
    "dll_sigma_m",
    "reacquisition_time_s",
    "track_lock",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

BUTTERWORTH_BETA = 1.23964643681047
"""Makes the Butterworth-filtered field's autocorrelation 1/e at tau0."""
CSM_RATE_HZ = 50.0
"""Output rate of the CSM field and of the lock state machine, Hz."""
CSM_OVERSAMPLE = 8
"""Sub-samples generated (and averaged) per output sample."""
_WARMUP_TAU0 = 10.0  # filter run-in before the first kept sample, in units of tau0

IPP_HEIGHT_M = 350e3
"""Height of the thin ionospheric shell holding the pierce points, m."""
_EARTH_RADIUS_M = 6371e3  # mean radius for the thin-shell geometry
_SLANT_EXPONENT = 0.9

S4_LOSS_OF_LOCK = 0.707
"""S4 at and above which the PLL loses lock (the Conker thermal term diverges at 1/sqrt(2))."""
PLL_LOSS_OF_LOCK_RAD = math.radians(15.0)
"""PLL jitter above which lock is lost, rad."""
CN0_LOSS_OF_LOCK_DBHZ = 26.0
"""Instantaneous C/N0 below which lock is lost if it lasts more than :data:`CN0_LOSS_HOLD_S`."""
CN0_LOSS_HOLD_S = 0.3
_REACQ_MEDIAN_S = 2.0
_REACQ_LOG_SIGMA = 0.35  # ln-space sigma: about 1.0 .. 4.0 s at 2 sigma
_REACQ_RANGE_S = (1.0, 5.0)

CHIP_LENGTH_M = 299792458.0 / 1.023e6
"""GPS C/A chip length, m."""
PLL_BN_HZ = 10.0
"""PLL noise bandwidth, Hz (3rd-order loop)."""
PLL_ETA_S = 0.01
"""PLL predetection integration time, s."""
PLL_ORDER = 3
DLL_BN_HZ = 1.0
"""DLL noise bandwidth, Hz."""
DLL_ETA_S = 0.02
"""DLL predetection integration time, s."""
DLL_SPACING_CHIPS = 0.5
"""Early-late correlator spacing, chips."""
PHASE_T_AT_S4_1_RAD2_HZ = 0.01
"""Phase-scintillation spectral strength T at 1 Hz for S4 = 1 (T scales as S4^2), rad^2/Hz."""
PHASE_SLOPE_P = 2.5
"""Slope p of the phase-scintillation power spectrum."""
_PLL_BN_PER_FN = {1: 0.25 * 2.0 * math.pi, 2: 0.53 * 2.0 * math.pi, 3: 0.7845 * 2.0 * math.pi}


def rice_k(s4: ArrayLike) -> FloatArray:
    """Rice K factor for intensity index ``s4``: inf at S4 = 0, 0 (Rayleigh) at S4 >= 1.

    ``m = max(1, 1/S4^2)``, ``K = sqrt(m^2 - m) / (m - sqrt(m^2 - m))``.
    """
    s = np.asarray(s4, dtype=np.float64)
    with np.errstate(all="ignore"):
        m = np.maximum(1.0, 1.0 / s**2)
        root = np.sqrt(m**2 - m)
        k = root / (m - root)
    return np.where(s <= 0.0, np.inf, np.where(s >= 1.0, 0.0, k))


def butterworth_cutoff_hz(tau0_s: float) -> float:
    """Cutoff of the CSM Butterworth filter for decorrelation time ``tau0_s`` (s), Hz."""
    return BUTTERWORTH_BETA / (math.sqrt(2.0) * math.pi * tau0_s)


def _unit_field(
    n: int, tau0_s: float, rng: np.random.Generator, rate_hz: float, oversample: int
) -> NDArray[np.complex128]:
    """``n`` samples at ``rate_hz`` of the filtered, sub-sample-averaged field, E|xi|^2 = 1."""
    from scipy import signal  # imported here: scipy.signal adds about 2 s to every start (harness.sensors.gauss_markov)

    fs = rate_hz * oversample
    b, a = signal.butter(2, butterworth_cutoff_hz(tau0_s), fs=fs)
    warm = math.ceil(_WARMUP_TAU0 * tau0_s * fs)
    impulse = np.zeros(warm + oversample)
    impulse[0] = 1.0
    g = np.convolve(signal.lfilter(b, a, impulse), np.full(oversample, 1.0 / oversample))
    gain = float(np.sum(g**2))
    white = rng.standard_normal(2 * (warm + n * oversample)).view(np.complex128) / math.sqrt(2.0)
    sub = signal.lfilter(b, a, white)[warm:]
    return np.asarray(sub.reshape(n, oversample).mean(axis=1) / math.sqrt(gain), dtype=np.complex128)


def csm_field(
    s4: ArrayLike,
    tau0_s: float,
    n: int,
    rng: np.random.Generator,
    rate_hz: float = CSM_RATE_HZ,
    oversample: int = CSM_OVERSAMPLE,
) -> NDArray[np.complex128]:
    """Cornell-model channel factor z, ``n`` samples at ``rate_hz`` (Hz), E|z|^2 = 1.

    ``s4`` is a scalar or an (n,) series (time-varying S4); ``tau0_s`` (s) is the field's
    decorrelation time. Where S4 = 0 the factor is exactly 1; with S4 = 0 everywhere no
    random numbers are drawn.
    """
    s = np.broadcast_to(np.asarray(s4, dtype=np.float64), (n,))
    if not np.any(s > 0.0):
        return np.ones(n, dtype=np.complex128)
    scatter = 1.0 / (1.0 + rice_k(s))  # E|xi|^2 share; the direct part carries the rest
    xi = _unit_field(n, tau0_s, rng, rate_hz, oversample)
    return np.sqrt(1.0 - scatter) + np.sqrt(scatter) * xi


def pierce_points(
    lat_rad: ArrayLike, lon_rad: ArrayLike, az_rad: ArrayLike, el_rad: ArrayLike, height_m: float = IPP_HEIGHT_M
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Ionospheric pierce points on a thin shell: (lat_rad, lon_rad, zenith angle chi at the IPP, rad).

    Receiver latitude/longitude broadcast against the links' azimuth/elevation (rad).
    """
    lat = np.asarray(lat_rad, dtype=np.float64)
    lon = np.asarray(lon_rad, dtype=np.float64)
    az = np.asarray(az_rad, dtype=np.float64)
    el = np.asarray(el_rad, dtype=np.float64)
    chi = np.arcsin(_EARTH_RADIUS_M / (_EARTH_RADIUS_M + height_m) * np.cos(el))
    psi = 0.5 * math.pi - el - chi  # Earth central angle receiver -> IPP
    ipp_lat = np.arcsin(np.sin(lat) * np.cos(psi) + np.cos(lat) * np.sin(psi) * np.cos(az))
    ipp_lon = lon + np.arcsin(np.clip(np.sin(psi) * np.sin(az) / np.cos(ipp_lat), -1.0, 1.0))
    return ipp_lat, ipp_lon, chi


def slant_s4(vertical_s4: ArrayLike, chi_rad: ArrayLike) -> FloatArray:
    """Slant S4 of a link: ``S4v (sec chi)^0.9`` capped at 1 (chi = zenith angle at the IPP)."""
    s = np.asarray(vertical_s4, dtype=np.float64) / np.cos(np.asarray(chi_rad, dtype=np.float64)) ** _SLANT_EXPONENT
    return np.minimum(s, 1.0)


def combine_s4(s4_layers: ArrayLike) -> FloatArray:
    """S4 of independent multiplicative screens stacked on axis 0: ``sqrt(prod(1 + S4^2) - 1)``, capped at 1."""
    s = np.asarray(s4_layers, dtype=np.float64)
    return np.minimum(np.sqrt(np.prod(1.0 + s**2, axis=0) - 1.0), 1.0)


class ScintillationSource(Protocol):
    """What the receiver needs from a source of scintillation."""

    @property
    def tau0_s(self) -> float:
        """Decorrelation time of the field, s."""
        ...

    def active(self, t_s: FloatArray, local_time_h: FloatArray) -> BoolArray:
        """(T,) True where the source can scintillate any link (the span that draws noise)."""
        ...

    def vertical_s4(
        self, t_s: FloatArray, local_time_h: FloatArray, ipp_lat_rad: FloatArray, ipp_lon_rad: FloatArray
    ) -> FloatArray:
        """(T, S) vertical S4 at the links' pierce points (``ipp_*`` have shape (T, S))."""
        ...


@dataclass(frozen=True)
class ScintillationWindow:
    """Scintillation of vertical strength ``s4`` everywhere during [start_s, end_s) (scenario time, s)."""

    start_s: float
    end_s: float
    s4: float
    tau0_s: float = 0.5

    def __post_init__(self) -> None:
        if not (self.end_s > self.start_s and 0.0 <= self.s4 <= 1.0 and self.tau0_s > 0.0):
            raise ValueError(f"bad scintillation window {self}: need end_s > start_s, 0 <= s4 <= 1, tau0_s > 0")

    def active(self, t_s: FloatArray, local_time_h: FloatArray) -> BoolArray:
        """(T,) True inside the window."""
        return (t_s >= self.start_s) & (t_s < self.end_s)

    def vertical_s4(
        self, t_s: FloatArray, local_time_h: FloatArray, ipp_lat_rad: FloatArray, ipp_lon_rad: FloatArray
    ) -> FloatArray:
        """(T, S) ``s4`` inside the window, 0 outside, the same at every pierce point."""
        return np.where(self.active(t_s, local_time_h)[:, None], self.s4, 0.0) * np.ones_like(ipp_lat_rad)


@dataclass(frozen=True)
class BubbleField:
    """Equatorial plasma bubbles over Brazil on a strong night (September to March).

    North-south bands ``width_m`` wide (full width at half maximum of a flat-topped
    ``exp(-ln2 (2 dx / width)^4)`` profile) spaced ``spacing_m`` apart east-west, drifting east
    at a speed falling linearly from ``drift_early_mps`` at onset to ``drift_late_mps`` at
    ``end_h``. One band's centre crosses the reference point (``ref_lat_rad``, ``ref_lon_rad``,
    default Sao Jose dos Campos) at local time ``overhead_h``; east-west distances are measured
    on the 350 km shell along the parallel ``ref_lat_rad``. The strength envelope is
    0 before ``onset_h``, rises linearly to 1 at ``peak_start_h``, stays 1 until
    ``peak_end_h`` and falls linearly to 0 at ``end_h`` (hours of local time; values past 24
    mean after midnight, e.g. 25.5 for 01:30). ``peak_s4`` is the vertical S4 at a band's core
    at full strength. The date is not checked: the field describes a night of the season.
    """

    peak_s4: float = 0.9
    width_m: float = 150e3
    spacing_m: float = 800e3
    drift_early_mps: float = 150.0
    drift_late_mps: float = 60.0
    onset_h: float = 20.5
    peak_start_h: float = 21.0
    peak_end_h: float = 23.0
    end_h: float = 25.5
    overhead_h: float = 22.0
    ref_lat_rad: float = math.radians(-23.2)
    ref_lon_rad: float = math.radians(-45.9)
    tau0_s: float = 0.5

    def __post_init__(self) -> None:
        if not (self.onset_h < self.peak_start_h <= self.peak_end_h < self.end_h <= self.onset_h + 24.0):
            raise ValueError(f"bubble times must satisfy onset_h < peak_start_h <= peak_end_h < end_h: {self}")
        if not self.onset_h <= self.overhead_h <= self.end_h:
            raise ValueError(f"bubble overhead_h must lie between onset_h and end_h: {self}")
        if not (0.0 <= self.peak_s4 <= 1.0 and self.width_m > 0 and self.spacing_m > 0 and self.tau0_s > 0):
            raise ValueError(f"bad bubble field {self}: need 0 <= peak_s4 <= 1 and positive sizes")

    def _hours_since_onset(self, local_time_h: FloatArray) -> FloatArray:
        return np.asarray((local_time_h - self.onset_h) % 24.0, dtype=np.float64)

    def envelope(self, local_time_h: ArrayLike) -> FloatArray:
        """Strength of the night's activity in [0, 1] at local time (h)."""
        h = self._hours_since_onset(np.asarray(local_time_h, dtype=np.float64))
        knots = np.array([self.onset_h, self.peak_start_h, self.peak_end_h, self.end_h]) - self.onset_h
        return np.interp(h, knots, [0.0, 1.0, 1.0, 0.0], right=0.0)

    def drift_m(self, local_time_h: ArrayLike) -> FloatArray:
        """Eastward distance the bands have drifted since onset (m); frozen after ``end_h``."""
        span_s = (self.end_h - self.onset_h) * 3600.0
        tau = np.minimum(self._hours_since_onset(np.asarray(local_time_h, dtype=np.float64)) * 3600.0, span_s)
        return self.drift_early_mps * tau + 0.5 * (self.drift_late_mps - self.drift_early_mps) * tau**2 / span_s

    def active(self, t_s: FloatArray, local_time_h: FloatArray) -> BoolArray:
        """(T,) True while the night's envelope is above zero."""
        return self.envelope(local_time_h) > 0.0

    def vertical_s4(
        self, t_s: FloatArray, local_time_h: FloatArray, ipp_lat_rad: FloatArray, ipp_lon_rad: FloatArray
    ) -> FloatArray:
        """(T, S) vertical S4 at the pierce points: the nearest band's profile times the envelope."""
        shell = (_EARTH_RADIUS_M + IPP_HEIGHT_M) * math.cos(self.ref_lat_rad)
        dlon = (ipp_lon_rad - self.ref_lon_rad + math.pi) % (2.0 * math.pi) - math.pi
        x = dlon * shell - (self.drift_m(local_time_h) - self.drift_m(self.overhead_h))[:, None]
        dx = (x + 0.5 * self.spacing_m) % self.spacing_m - 0.5 * self.spacing_m
        profile = np.exp(-math.log(2.0) * (2.0 * dx / self.width_m) ** 4)
        return self.peak_s4 * self.envelope(local_time_h)[:, None] * profile


def _lin(cn0_dbhz: ArrayLike) -> FloatArray:
    return np.asarray(10.0 ** (np.asarray(cn0_dbhz, dtype=np.float64) / 10.0))


def _fade_terms(s4: ArrayLike) -> tuple[FloatArray, FloatArray, BoolArray]:
    """(1 - S4^2), (1 - 2 S4^2) and the loss-of-lock mask S4 >= :data:`S4_LOSS_OF_LOCK`."""
    s = np.asarray(s4, dtype=np.float64)
    return 1.0 - s**2, 1.0 - 2.0 * s**2, s >= S4_LOSS_OF_LOCK


def pll_thermal_var_rad2(
    cn0_dbhz: ArrayLike, s4: ArrayLike, bn_hz: float = PLL_BN_HZ, eta_s: float = PLL_ETA_S
) -> FloatArray:
    """Conker PLL thermal-noise variance (rad^2) with amplitude scintillation; inf at loss of lock."""
    c = _lin(cn0_dbhz)
    one, two, lost = _fade_terms(s4)
    with np.errstate(divide="ignore", invalid="ignore"):
        var = bn_hz * (1.0 + 1.0 / (2.0 * eta_s * c * two)) / (c * one)
    return np.where(lost, np.inf, var)


def pll_phase_var_rad2(
    s4: ArrayLike,
    bn_hz: float = PLL_BN_HZ,
    order: int = PLL_ORDER,
    t_at_s4_1_rad2_hz: float = PHASE_T_AT_S4_1_RAD2_HZ,
    p: float = PHASE_SLOPE_P,
) -> FloatArray:
    """Conker phase-scintillation PLL variance ``pi T / (k fn^(p-1) sin((2k+1-p) pi / (2k)))`` (rad^2).

    ``T = t_at_s4_1_rad2_hz S4^2`` (phase and amplitude scintillation taken as co-varying);
    ``fn = bn_hz / (2 pi 0.7845)`` for a 3rd-order loop (Kaplan's Bn/omega_n ratios).
    """
    if not 1.0 < p < 2.0 * order:
        raise ValueError(f"phase spectral slope p={p} must lie in (1, {2 * order}) for a loop of order {order}")
    fn = bn_hz / _PLL_BN_PER_FN[order]
    t = t_at_s4_1_rad2_hz * np.asarray(s4, dtype=np.float64) ** 2
    return np.asarray(math.pi * t / (order * fn ** (p - 1.0) * math.sin((2 * order + 1 - p) * math.pi / (2 * order))))


def pll_sigma_rad(
    cn0_dbhz: ArrayLike,
    s4: ArrayLike,
    bn_hz: float = PLL_BN_HZ,
    eta_s: float = PLL_ETA_S,
    t_at_s4_1_rad2_hz: float = PHASE_T_AT_S4_1_RAD2_HZ,
) -> FloatArray:
    """PLL jitter (rad): thermal and phase-scintillation terms in quadrature; inf at loss of lock."""
    return np.sqrt(
        pll_thermal_var_rad2(cn0_dbhz, s4, bn_hz, eta_s)
        + pll_phase_var_rad2(s4, bn_hz, t_at_s4_1_rad2_hz=t_at_s4_1_rad2_hz)
    )


def dll_var_chips2(
    cn0_dbhz: ArrayLike,
    s4: ArrayLike,
    bn_hz: float = DLL_BN_HZ,
    eta_s: float = DLL_ETA_S,
    spacing_chips: float = DLL_SPACING_CHIPS,
) -> FloatArray:
    """Conker DLL tracking variance (chips^2) with amplitude scintillation; inf at loss of lock."""
    c = _lin(cn0_dbhz)
    one, two, lost = _fade_terms(s4)
    with np.errstate(divide="ignore", invalid="ignore"):
        var = bn_hz * spacing_chips * (1.0 + 1.0 / (eta_s * c * two)) / (2.0 * c * one)
    return np.where(lost, np.inf, var)


def dll_sigma_m(
    cn0_dbhz: ArrayLike,
    s4: ArrayLike,
    bn_hz: float = DLL_BN_HZ,
    eta_s: float = DLL_ETA_S,
    spacing_chips: float = DLL_SPACING_CHIPS,
) -> FloatArray:
    """DLL pseudorange jitter (m) on the C/A code; inf at loss of lock."""
    return np.sqrt(dll_var_chips2(cn0_dbhz, s4, bn_hz, eta_s, spacing_chips)) * CHIP_LENGTH_M


def reacquisition_time_s(rng: np.random.Generator) -> float:
    """A reacquisition delay (s): log-normal, median 2 s, clipped to 1..5 s."""
    lo, hi = _REACQ_RANGE_S
    return float(np.clip(_REACQ_MEDIAN_S * math.exp(_REACQ_LOG_SIGMA * rng.standard_normal()), lo, hi))


def _run_length(x: BoolArray) -> NDArray[np.int64]:
    """Number of consecutive True samples ending at each index (0 where ``x`` is False)."""
    idx = np.arange(x.size)
    last_false = np.maximum.accumulate(np.where(x, -1, idx))
    return np.where(x, idx - last_false, 0)


def track_lock(hard_loss: BoolArray, low_cn0: BoolArray, dt_s: float, rng: np.random.Generator) -> BoolArray:
    """Lock state of one link on a uniform grid of step ``dt_s`` (s).

    Lock is lost at once where ``hard_loss`` (satellite below the mask, S4 >= 0.707 or PLL
    jitter > 15 deg) and when ``low_cn0`` (instantaneous C/N0 < 26 dB-Hz) has lasted more
    than 0.3 s. After a loss, lock returns once the signal has been good (neither flag set)
    for a reacquisition delay drawn from ``rng`` (one draw per loss, in time order; rounded up
    to whole grid steps). The link
    starts locked unless ``hard_loss[0]``.
    """
    n = hard_loss.size
    locked = np.zeros(n, dtype=bool)
    trigger = hard_loss | (_run_length(low_cn0) * dt_s > CN0_LOSS_HOLD_S + 1e-9)
    triggers = np.flatnonzero(trigger)
    good_run = _run_length(~hard_loss & ~low_cn0)
    k = 0
    is_locked = not bool(hard_loss[0])
    while k < n:
        if is_locked:
            i = int(np.searchsorted(triggers, k))
            j = int(triggers[i]) if i < triggers.size else n
            locked[k:j] = True
        else:
            need = max(1, math.ceil(reacquisition_time_s(rng) / dt_s - 1e-9))
            ready = good_run[k:] >= need
            j = k + int(np.argmax(ready)) + 1 if ready.any() else n
        k = j
        is_locked = not is_locked
    return locked
