"""A GNSS receiver along a truth trajectory: link budget, tracking, pseudoranges, WLS fixes.

Per epoch (``rate_hz``) and per satellite of the constellation:

1. geometry from the almanac (WGS-84 ECEF, m; azimuth/elevation, rad); a link is *visible*
   when healthy and at or above the elevation mask;
2. nominal C/N0 ``cn0_zenith_dbhz - cn0_drop_db (1 - sin el)`` (dB-Hz), +3 dB while a spoofer
   is active, then lowered by the jammers (:mod:`.interference`);
3. slant S4 from the scintillation sources (:mod:`.scintillation`), Cornell-model fading at
   50 Hz where a source is active, and the lock state machine on a 50 Hz grid (loss of
   lock below the mask, at S4 >= 0.707, PLL jitter > 15 deg, or C/N0 < 26 dB-Hz for > 0.3 s;
   log-normal reacquisition);
4. pseudorange = range + true receiver clock + Gauss-Markov ionosphere (``iono_sigma_*``,
   the evening value between ``evening_start_h`` and ``evening_end_h`` local time),
   troposphere/clock/ephemeris and multipath terms + white DLL jitter (Conker, from the mean
   C/N0 and S4) + the spoofer's consistent shift;
5. weighted least squares for ECEF position and clock (weights 1/sigma^2 of the full
   budget), covariance ``(H^T W H)^-1`` rotated to NED at the fix;
6. pseudorange rate (Doppler) = range rate + clock drift + white tracking jitter
   (:func:`range_rate_sigma_mps`: FLL thermal jitter with Conker's amplitude-fading terms,
   plus the Conker phase-scintillation PLL error differenced over the fix interval), and a
   weighted least-squares fix for ECEF velocity and clock drift through the same geometry,
   covariance rotated to NED.

The error of a fix splits, through the WLS gain ``A = (H^T W H)^-1 H^T W`` (position rows, NED),
into a white part (the DLL jitter: ``cov_white_ned_m2 = A diag(sigma_DLL^2) A^T``) and one
correlated term per tracked link and Gauss-Markov budget term: ``A[:, s] sigma u``, ``u`` the
term's unit-variance Gauss-Markov process (named ``gnss.<term>.prnNN``, correlation time of the
term). A filter that keeps ``u`` as states sees the fix error exactly as it is made: correlated
over the budget's time constants, and jumping when a link enters or leaves the solution (the
gain of every link changes with the geometry). ``cov_ned_m2`` is the sum of both parts.

An epoch is valid when no outage window covers it, at least 4 links are tracked and the
PDOP of the tracked links is at most ``max_pdop``; the velocity fix is valid with the
position fix. Under spoofing the signals describe the false position and velocity (the
spoofer's drag), so both fixes follow it.

Phases, in priority order: ``outage`` (inside an outage window) > ``spoofing`` (spoofer
active) > ``jamming`` (the jammers lower C/N0 by >= 3 dB) > ``scintillation`` (a visible
link has S4 >= 0.3) > ``nominal``.

Time: ``t_s`` is seconds since scenario start; GPS time of week = ``start_gps_tow_s + t_s``
(the almanac's week); local time of day (h) = GPS time of day / 3600 + ``local_time_offset_h``
(leap seconds ignored). Every random term has its own named generator under ``seed``
(``gnss.iono.prn07``, ``gnss.scint.prn07.bubbles``, ``gnss.clock``...), so adding a
satellite, a source or a component leaves the other streams unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, cast, get_args

import numpy as np
from numpy.typing import NDArray

from harness.flight.trajectory import Trajectory
from harness.rng import generator
from harness.sensors.gauss_markov import gauss_markov
from harness.sensors.gnss.almanac import (
    Almanac,
    constellation,
    dop,
    ecef_to_geodetic,
    geodetic_to_ecef,
    look_angles,
    ned_rotation,
)
from harness.sensors.gnss.interference import (
    N0_DBW_HZ,
    Jammer,
    Spoofer,
    effective_cn0_dbhz,
    jammer_power_dbw,
    spoof_offset_ned_m,
    spoof_velocity_ned_mps,
)
from harness.sensors.gnss.scintillation import (
    CN0_LOSS_OF_LOCK_DBHZ,
    CSM_RATE_HZ,
    DLL_BN_HZ,
    DLL_ETA_S,
    DLL_SPACING_CHIPS,
    PHASE_T_AT_S4_1_RAD2_HZ,
    PLL_BN_HZ,
    PLL_ETA_S,
    PLL_LOSS_OF_LOCK_RAD,
    S4_LOSS_OF_LOCK,
    BubbleField,
    ScintillationSource,
    ScintillationWindow,
    combine_s4,
    csm_field,
    dll_sigma_m,
    pierce_points,
    pll_phase_var_rad2,
    pll_sigma_rad,
    slant_s4,
    track_lock,
)

__all__ = [
    "Phase",
    "PHASES",
    "JAMMING_PHASE_DB",
    "SCINTILLATION_PHASE_S4",
    "OutageWindow",
    "ReceiverConfig",
    "GnssEpoch",
    "L1_WAVELENGTH_M",
    "range_rate_sigma_mps",
    "simulate_receiver",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

Phase = Literal["nominal", "outage", "scintillation", "jamming", "spoofing"]
PHASES: tuple[Phase, ...] = get_args(Phase)
"""Phase labels of :class:`GnssEpoch` (priority: outage > spoofing > jamming > scintillation > nominal)."""
JAMMING_PHASE_DB = 3.0
"""C/N0 loss (dB) from the jammers at and above which an epoch is in the jamming phase."""
SCINTILLATION_PHASE_S4 = 0.3
"""Slant S4 of any visible link at and above which an epoch is in the scintillation phase."""
_MIN_SATS = 4
_C_MPS = 299792458.0
_CLOCK_BIAS_SIGMA_S = 1e-6  # true receiver clock: bias at t = 0 ...
_CLOCK_DRIFT_SIGMA = 1e-7  # ... and frequency offset (s/s), both Gaussian per run
_WLS_MAX_ITER = 12
_WLS_TOL_M = 1e-4
L1_WAVELENGTH_M = _C_MPS / 1575.42e6
"""GPS L1 carrier wavelength, m."""
_SAT_VELOCITY_STEP_S = 1.0  # central difference of the almanac orbits for satellite velocities


@dataclass(frozen=True)
class OutageWindow:
    """No GNSS at all during [start_s, end_s) (scenario time, s): no links tracked, no fix."""

    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        if not self.end_s > self.start_s:
            raise ValueError(f"outage window needs end_s > start_s, got {self}")


@dataclass(frozen=True)
class ReceiverConfig:
    """Receiver and error-budget settings (SI units, rad; C/N0 in dB-Hz), with the sheet's defaults.

    ``cn0_*``: nominal C/N0 = ``cn0_zenith_dbhz - cn0_drop_db (1 - sin el)`` (48 dB-Hz at zenith,
    39 dB-Hz at 10 deg). Error terms are first-order Gauss-Markov (sigma, correlation time);
    the ionosphere takes ``iono_sigma_evening_m`` between ``evening_start_h`` and
    ``evening_end_h`` local time (wrapping past midnight), ``iono_sigma_day_m`` otherwise.
    ``constellation`` is a name of :data:`~harness.sensors.gnss.almanac.CONSTELLATIONS` or a
    YUMA file path. Tracking loops: Conker defaults (3rd-order PLL);
    ``phase_t_at_s4_1_rad2_hz`` is the phase-scintillation strength T at S4 = 1, scaled by S4^2.
    Doppler: a frequency-lock loop of noise bandwidth ``fll_bn_hz`` and predetection time
    ``fll_eta_s`` (2 Hz, 10 ms: about 0.05 m/s per link at 45 dB-Hz).
    """

    rate_hz: float = 5.0
    mask_rad: float = math.radians(10.0)
    constellation: str = "gps-ed259"
    max_pdop: float = 8.0
    cn0_zenith_dbhz: float = 48.0
    cn0_drop_db: float = 11.0
    iono_sigma_day_m: float = 2.0
    iono_sigma_evening_m: float = 5.0
    evening_start_h: float = 18.0
    evening_end_h: float = 2.0
    iono_tau_s: float = 1800.0
    tropo_clock_ephem_sigma_m: float = 1.5
    tropo_clock_ephem_tau_s: float = 1800.0
    multipath_sigma_m: float = 0.5
    multipath_tau_s: float = 30.0
    pll_bn_hz: float = PLL_BN_HZ
    pll_eta_s: float = PLL_ETA_S
    phase_t_at_s4_1_rad2_hz: float = PHASE_T_AT_S4_1_RAD2_HZ
    dll_bn_hz: float = DLL_BN_HZ
    dll_eta_s: float = DLL_ETA_S
    dll_spacing_chips: float = DLL_SPACING_CHIPS
    fll_bn_hz: float = 2.0
    fll_eta_s: float = 0.01

    def __post_init__(self) -> None:
        if not 0.0 < self.rate_hz <= CSM_RATE_HZ:
            raise ValueError(f"rate_hz must be in (0, {CSM_RATE_HZ:g}] Hz, got {self.rate_hz}")
        if not 0.0 <= self.mask_rad < 0.5 * math.pi:
            raise ValueError(f"mask_rad must be in [0, pi/2), got {self.mask_rad}")
        constellation(self.constellation)  # raises on an unknown name


@dataclass(frozen=True)
class GnssEpoch:
    """One receiver epoch at scenario time ``t_s`` (s).

    ``phase`` is one of :data:`PHASES`, chosen by the priority outage > spoofing > jamming >
    scintillation > nominal (see the module docstring for each condition). Position is
    geodetic WGS-84 (rad, m above the ellipsoid) and ``v_ned_mps`` (3,) the NED velocity
    (m/s), NaN when not ``valid``; ``cov_ned_m2`` (3, 3) is the WLS position covariance in NED
    at the fix (m^2, NaN when not valid); ``clock_bias_m`` is the WLS receiver clock estimate
    (m, NaN when not valid). The position error splits (module docstring) into a white part of
    covariance ``cov_white_ned_m2`` (3, 3) and the correlated terms ``error_keys`` (K,) with
    correlation times ``error_tau_s`` (K,) and NED gains ``error_gain_ned_m`` (K, 3): error =
    white + sum_k gain_k u_k, u_k unit-variance Gauss-Markov (empty when not valid).
    ``cov_vel_ned_m2`` (3, 3) is the Doppler WLS velocity covariance, (m/s)^2 (white; NaN when
    not valid). Arrays are read-only. ``pdop``/``hdop`` are those of the
    tracked links (NaN with fewer than 4). ``prns``, ``cn0_dbhz`` (instantaneous, with fading,
    jamming and spoofing), ``s4`` (slant, all sources) and ``tracked`` list every *visible*
    link (healthy, above the mask) in PRN order; ``n_tracked`` counts the tracked ones (0
    during an outage). Under spoofing the fix, velocity and clock follow the spoofer while
    ``valid`` stays True and the covariance stays nominal: the receiver does not detect it.
    """

    t_s: float
    valid: bool
    phase: Phase
    lat_rad: float
    lon_rad: float
    alt_m: float
    v_ned_mps: FloatArray
    cov_ned_m2: FloatArray
    n_tracked: int
    pdop: float
    hdop: float
    prns: tuple[int, ...]
    cn0_dbhz: tuple[float, ...]
    s4: tuple[float, ...]
    tracked: tuple[bool, ...]
    clock_bias_m: float
    cov_white_ned_m2: FloatArray
    error_keys: tuple[str, ...]
    error_tau_s: tuple[float, ...]
    error_gain_ned_m: FloatArray
    cov_vel_ned_m2: FloatArray


@dataclass(frozen=True)
class _Truth:
    """Truth at the epochs: geodetic (T,), ECEF (T, 3), NED velocity (T, 3)."""

    t_s: FloatArray
    lat_rad: FloatArray
    lon_rad: FloatArray
    alt_m: FloatArray
    ecef_m: FloatArray
    v_ned_mps: FloatArray


def _truth_at(trajectory: Trajectory, t_s: FloatArray) -> _Truth:
    """Linear interpolation of the truth at ``t_s`` (longitude unwrapped first)."""
    tt = trajectory.t_s
    lat = np.interp(t_s, tt, trajectory.lat_rad)
    lon = np.interp(t_s, tt, np.unwrap(trajectory.lon_rad))
    lon = (lon + math.pi) % (2.0 * math.pi) - math.pi
    alt = np.interp(t_s, tt, trajectory.alt_m)
    vel = np.stack([np.interp(t_s, tt, trajectory.v_ned_mps[:, i]) for i in range(3)], axis=-1)
    return _Truth(t_s, lat, lon, alt, geodetic_to_ecef(lat, lon, alt), vel)


def _hours_in(local_time_h: FloatArray, start_h: float, end_h: float) -> BoolArray:
    """True where local time (h) lies in [start_h, end_h), wrapping past midnight."""
    return np.asarray((local_time_h - start_h) % 24.0 < (end_h - start_h) % 24.0)


def _link_name(prn: int) -> str:
    return f"prn{prn:02d}"


@dataclass(frozen=True)
class _Links:
    """Per-epoch link state (T, S): tracked flag, instantaneous C/N0, slant S4, DLL and Doppler sigmas."""

    tracked: BoolArray
    cn0_dbhz: FloatArray
    s4: FloatArray
    dll_sigma_m: FloatArray
    rate_sigma_mps: FloatArray


def _track_links(
    prns: Sequence[int],
    el_rad: FloatArray,
    visible: BoolArray,
    cn0_eff_dbhz: FloatArray,
    sources: Sequence[tuple[str, ScintillationSource, FloatArray, BoolArray]],
    t_s: FloatArray,
    config: ReceiverConfig,
    seed: int,
    progress: Callable[[float], None],
) -> _Links:
    """Fading, lock state and tracking noise of every link on the 50 Hz grid, sampled at the epochs.

    ``sources`` holds (name, source, slant S4 (T, S), active (T,)) per scintillation source;
    a source draws fading noise over its active span only, for the links it reaches.
    """
    n_t, n_s = el_rad.shape
    t0 = float(t_s[0])
    dt = 1.0 / CSM_RATE_HZ
    n_grid = int(math.floor((float(t_s[-1]) - t0) * CSM_RATE_HZ + 1e-9)) + 1
    pos = np.arange(n_grid) * dt * config.rate_hz
    i0 = np.minimum(pos.astype(np.int64), n_t - 1)
    i1 = np.minimum(i0 + 1, n_t - 1)
    frac = pos - i0

    def grid(x: FloatArray) -> FloatArray:
        """Epoch series (T,) linearly interpolated onto the 50 Hz grid."""
        return np.asarray(x[i0] * (1.0 - frac) + x[i1] * frac)

    spans = []
    for _, _, _, active in sources:
        on = np.flatnonzero(grid(active.astype(np.float64)) > 0.0)
        spans.append((int(on[0]), int(on[-1]) + 1) if on.size else (0, 0))
    at_epoch = np.minimum(np.round((t_s - t0) * CSM_RATE_HZ).astype(np.int64), n_grid - 1)
    tracked = np.zeros((n_t, n_s), dtype=bool)
    cn0 = np.full((n_t, n_s), np.nan)
    s4 = np.zeros((n_t, n_s))
    sigma = np.full((n_t, n_s), np.inf)
    rate_sigma = np.full((n_t, n_s), np.inf)
    for s, prn in enumerate(prns):
        progress(s / n_s)
        if not visible[:, s].any():
            continue
        name = _link_name(prn)
        intensity = np.ones(n_grid)
        layers = [np.zeros(n_grid)]
        for (src_name, source, s4_src, _), (g0, g1) in zip(sources, spans, strict=True):
            s4_grid = grid(s4_src[:, s])
            layers.append(s4_grid)
            if np.any(s4_grid[g0:g1] > 0.0):
                z = csm_field(s4_grid[g0:g1], source.tau0_s, g1 - g0, generator(seed, f"gnss.scint.{name}.{src_name}"))
                intensity[g0:g1] *= np.abs(z) ** 2
        s4_link = combine_s4(layers)
        cn0_mean = grid(cn0_eff_dbhz[:, s])
        with np.errstate(divide="ignore"):
            cn0_inst = cn0_mean + 10.0 * np.log10(intensity)
        pll = pll_sigma_rad(cn0_mean, s4_link, config.pll_bn_hz, config.pll_eta_s, config.phase_t_at_s4_1_rad2_hz)
        hard = (grid(el_rad[:, s]) < config.mask_rad) | ~(pll <= PLL_LOSS_OF_LOCK_RAD)
        locked = track_lock(hard, cn0_inst < CN0_LOSS_OF_LOCK_DBHZ, dt, generator(seed, f"gnss.reacq.{name}"))
        tracked[:, s] = locked[at_epoch] & visible[:, s]
        cn0[:, s] = cn0_inst[at_epoch]
        s4[:, s] = s4_link[at_epoch]
        sigma[:, s] = dll_sigma_m(
            cn0_mean[at_epoch], s4_link[at_epoch], config.dll_bn_hz, config.dll_eta_s, config.dll_spacing_chips
        )
        rate_sigma[:, s] = range_rate_sigma_mps(cn0_mean[at_epoch], s4_link[at_epoch], config)
    return _Links(tracked, cn0, s4, sigma, rate_sigma)


def range_rate_sigma_mps(cn0_dbhz: FloatArray, s4: FloatArray, config: ReceiverConfig) -> FloatArray:
    """Pseudorange-rate (Doppler) jitter (m/s) of one link at mean C/N0 (dB-Hz) and slant S4; inf at loss of lock.

    FLL thermal frequency jitter (Kaplan and Hegarty, tracking-loop chapter, F = 1), with the
    amplitude-fading terms Conker applies to the PLL and DLL: ``sigma_f^2 = 4 Bn (1 + 1 / (T c/n0
    (1 - 2 S4^2))) / ((2 pi T)^2 c/n0 (1 - S4^2))`` Hz^2 (Bn ``fll_bn_hz``, T ``fll_eta_s``), plus
    the Conker phase-scintillation PLL error differenced over one fix interval T_fix:
    ``2 sigma_phiS^2 / (2 pi T_fix)^2``; converted with the L1 wavelength.
    """
    c = 10.0 ** (np.asarray(cn0_dbhz, dtype=np.float64) / 10.0)
    s4 = np.asarray(s4, dtype=np.float64)
    one, two = 1.0 - s4**2, 1.0 - 2.0 * s4**2
    t = config.fll_eta_s
    with np.errstate(divide="ignore", invalid="ignore"):
        freq_var = 4.0 * config.fll_bn_hz * (1.0 + 1.0 / (t * c * two)) / ((2.0 * math.pi * t) ** 2 * c * one)
    phase_var = pll_phase_var_rad2(s4, config.pll_bn_hz, t_at_s4_1_rad2_hz=config.phase_t_at_s4_1_rad2_hz)
    fix_interval = 1.0 / config.rate_hz
    var = L1_WAVELENGTH_M**2 * (freq_var + 2.0 * phase_var / (2.0 * math.pi * fix_interval) ** 2)
    lost = s4 >= S4_LOSS_OF_LOCK
    return np.asarray(np.where(lost, np.inf, np.sqrt(np.where(lost, 1.0, var))))


def _wls(sat_ecef_m: FloatArray, rho_m: FloatArray, weight: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Batched Gauss-Newton WLS for ECEF position and clock (m) from the Earth's centre.

    ``sat_ecef_m`` (V, S, 3), ``rho_m`` (V, S), ``weight`` (V, S) with 0 for unused links.
    Returns the state (V, 4), its covariance (V, 4, 4) and the gain ``(H^T W H)^-1 H^T W``
    (V, 4, S) at the solution: the state's response to a pseudorange error (0 for unused links).
    """
    x = np.zeros((rho_m.shape[0], 4))
    normal = np.zeros((rho_m.shape[0], 4, 4))
    hw = np.zeros(rho_m.shape + (4,))
    for _ in range(_WLS_MAX_ITER):
        los = sat_ecef_m - x[:, None, :3]
        rng = np.linalg.norm(los, axis=-1)
        h = np.concatenate([-los / rng[..., None], np.ones(rng.shape + (1,))], axis=-1)
        hw = h * weight[..., None]
        normal = np.einsum("vsi,vsj->vij", hw, h)
        resid = np.where(weight > 0.0, rho_m - rng - x[:, 3:4], 0.0)
        step = np.linalg.solve(normal, np.einsum("vsi,vs->vi", hw, resid)[..., None])[..., 0]
        x += step
        if step.size == 0 or np.max(np.abs(step)) < _WLS_TOL_M:
            break
    cov = np.asarray(np.linalg.inv(normal), dtype=np.float64)
    return x, cov, np.einsum("vij,vsj->vis", cov, hw)


def _velocity_wls(
    los_m: FloatArray, sat_vel_mps: FloatArray, rate_mps: FloatArray, weight: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Batched WLS for ECEF velocity (m/s) and clock drift (m/s) from pseudorange rates.

    ``los_m`` (V, S, 3): receiver-to-satellite vectors (ECEF, m) from the position fix;
    ``sat_vel_mps`` (V, S, 3) satellite ECEF velocities; ``rate_mps`` (V, S) measured
    pseudorange rates; ``weight`` (V, S) 1/sigma^2 with 0 for unused links. The model
    ``rate = (v_sat - v) . u + drift`` is linear: one solve. Returns (V, 4) and (V, 4, 4).
    """
    u = los_m / np.linalg.norm(los_m, axis=-1, keepdims=True)
    h = np.concatenate([-u, np.ones(u.shape[:-1] + (1,))], axis=-1)
    hw = h * weight[..., None]
    cov = np.asarray(np.linalg.inv(np.einsum("vsi,vsj->vij", hw, h)), dtype=np.float64)
    resid = np.where(weight > 0.0, rate_mps - np.einsum("vsi,vsi->vs", sat_vel_mps, u), 0.0)
    return np.einsum("vij,vj->vi", cov, np.einsum("vsi,vs->vi", hw, resid)), cov


def _phases(outage: BoolArray, spoofing: BoolArray, jam_loss_db: FloatArray, s4_max: FloatArray) -> list[Phase]:
    """Phase label per epoch by the priority outage > spoofing > jamming > scintillation > nominal."""
    labels = np.select(
        [outage, spoofing, jam_loss_db >= JAMMING_PHASE_DB, s4_max >= SCINTILLATION_PHASE_S4],
        ["outage", "spoofing", "jamming", "scintillation"],
        default="nominal",
    )
    return [cast(Phase, str(x)) for x in labels]


def _signal_levels(
    el_rad: FloatArray,
    truth: _Truth,
    config: ReceiverConfig,
    jammers: Sequence[Jammer],
    spoof_on: BoolArray,
    spoof_gain_db: float,
) -> tuple[FloatArray, FloatArray]:
    """Nominal C/N0 (with the spoofer's power advantage) and effective C/N0 under the jammers, (T, S) dB-Hz."""
    cn0 = config.cn0_zenith_dbhz - config.cn0_drop_db * (1.0 - np.sin(el_rad))
    cn0 = cn0 + np.where(spoof_on, spoof_gain_db, 0.0)[:, None]
    jam = np.zeros((truth.t_s.size, 0))
    if jammers:
        jam = np.stack(
            [jammer_power_dbw(j, truth.ecef_m, truth.lat_rad, truth.lon_rad, truth.t_s) for j in jammers], axis=-1
        )
    js_db = jam[:, None, :] - (cn0 + N0_DBW_HZ)[..., None]
    return cn0, effective_cn0_dbhz(cn0, js_db, np.array([j.q for j in jammers]))


def _budget(local_h: FloatArray, config: ReceiverConfig) -> list[tuple[str, FloatArray, float]]:
    """The Gauss-Markov pseudorange terms: (name, sigma per epoch (T,) in m, correlation time s)."""
    n_t = local_h.size
    iono_sigma = np.where(
        _hours_in(local_h, config.evening_start_h, config.evening_end_h),
        config.iono_sigma_evening_m,
        config.iono_sigma_day_m,
    )
    return [
        ("iono", iono_sigma, config.iono_tau_s),
        ("tce", np.full(n_t, config.tropo_clock_ephem_sigma_m), config.tropo_clock_ephem_tau_s),
        ("multipath", np.full(n_t, config.multipath_sigma_m), config.multipath_tau_s),
    ]


def _pseudorange_errors(
    prns: Sequence[int],
    used: BoolArray,
    dll_sigma: FloatArray,
    budget: Sequence[tuple[str, FloatArray, float]],
    config: ReceiverConfig,
    seed: int,
) -> tuple[FloatArray, FloatArray]:
    """Pseudorange errors (T, S) in m and the variance (T, S) in m^2 the WLS weights by.

    The Gauss-Markov ``budget`` terms on every link, DLL jitter (white) on the tracked ones;
    one generator per term and link.
    """
    n_t = used.shape[0]
    dt = 1.0 / config.rate_hz
    tracking = np.where(used, dll_sigma, 0.0)
    errors = np.zeros(used.shape)
    variance = tracking**2
    for s, prn in enumerate(prns):
        name = _link_name(prn)
        for term, sigma, tau in budget:
            errors[:, s] += sigma * gauss_markov(generator(seed, f"gnss.{term}.{name}"), n_t, 1, 1.0, tau, dt)[:, 0]
        errors[:, s] += tracking[:, s] * generator(seed, f"gnss.track.{name}").standard_normal(n_t)
    for _, sigma, _ in budget:
        variance += sigma[:, None] ** 2
    return errors, variance


def _spoof_shift_m(spoofer: Spoofer, truth: _Truth, sat_ecef_m: FloatArray, range_m: FloatArray) -> FloatArray:
    """(T, S) pseudorange change (m) that moves every link to the spoofed position and clock; 0 when off."""
    r_ned = ned_rotation(truth.lat_rad, truth.lon_rad)
    false_pos = truth.ecef_m + np.einsum("tji,tj->ti", r_ned, spoof_offset_ned_m(spoofer, truth.t_s))
    shift = np.linalg.norm(sat_ecef_m - false_pos[:, None, :], axis=-1) - range_m + spoofer.clock_m(truth.t_s)[:, None]
    return np.where(spoofer.active(truth.t_s)[:, None], shift, 0.0)


def _satellite_velocities(almanac: Almanac, gps_tow_s: FloatArray) -> FloatArray:
    """(T, S, 3) satellite velocities in the rotating ECEF frame (m/s), by a central difference of the orbits."""
    h = 0.5 * _SAT_VELOCITY_STEP_S
    return np.asarray((almanac.ecef_m(gps_tow_s + h) - almanac.ecef_m(gps_tow_s - h)) / _SAT_VELOCITY_STEP_S)


def _range_rates(almanac: Almanac, gps_tow_s: FloatArray, truth: _Truth, spoofer: Spoofer | None) -> FloatArray:
    """(T, S) true range rates (m/s) of every satellite as the signals describe them.

    Relative ECEF velocity along the line of sight from the receiver; under spoofing, from the
    false position moving with the false velocity (truth plus the drag, NED at the false position).
    """
    r_ned = ned_rotation(truth.lat_rad, truth.lon_rad)
    v_ned = truth.v_ned_mps
    pos = truth.ecef_m
    if spoofer is not None:
        v_ned = v_ned + spoof_velocity_ned_mps(spoofer, truth.t_s)
        pos = pos + np.einsum("tji,tj->ti", r_ned, spoof_offset_ned_m(spoofer, truth.t_s))
        lat, lon, _ = ecef_to_geodetic(pos)
        r_ned = ned_rotation(lat, lon)
    v_rx = np.einsum("tji,tj->ti", r_ned, v_ned)
    los = almanac.ecef_m(gps_tow_s) - pos[:, None, :]
    u = los / np.linalg.norm(los, axis=-1, keepdims=True)
    return np.asarray(np.einsum("tsi,tsi->ts", _satellite_velocities(almanac, gps_tow_s) - v_rx[:, None, :], u))


def _readonly(a: FloatArray) -> FloatArray:
    b = a.copy()
    b.setflags(write=False)
    return b


def simulate_receiver(
    trajectory: Trajectory,
    config: ReceiverConfig,
    seed: int,
    *,
    start_gps_tow_s: float,
    local_time_offset_h: float,
    outages: Sequence[OutageWindow] = (),
    scintillation: Sequence[ScintillationWindow] = (),
    bubbles: BubbleField | None = None,
    jammers: Sequence[Jammer] = (),
    spoofer: Spoofer | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> list[GnssEpoch]:
    """Simulate the receiver along ``trajectory`` at ``config.rate_hz`` from its first sample.

    Epochs fall at ``t_s[0] + k / rate_hz`` up to the trajectory's end. ``progress(done, total)``
    is called with the work done and the total, in seconds of flight, as the simulation goes.
    See the module docstring for the models, frames, time origins and phase rule.
    """
    duration = trajectory.duration_s

    def report(fraction: float) -> None:
        if progress is not None:
            progress(duration * fraction, duration)

    almanac: Almanac = constellation(config.constellation)
    prns = almanac.prns
    n_t = int(math.floor(duration * config.rate_hz + 1e-9)) + 1
    truth = _truth_at(trajectory, float(trajectory.t_s[0]) + np.arange(n_t) / config.rate_hz)
    t = truth.t_s
    gps_tow = start_gps_tow_s + t
    local_h = (gps_tow / 3600.0 + local_time_offset_h) % 24.0
    sat = almanac.ecef_m(gps_tow)
    az, el, range_m = look_angles(truth.ecef_m, truth.lat_rad, truth.lon_rad, sat)
    visible = (el >= config.mask_rad) & almanac.healthy

    spoof_on = spoofer.active(t) if spoofer is not None else np.zeros(n_t, dtype=bool)
    spoof_gain = spoofer.power_advantage_db if spoofer is not None else 0.0
    cn0, cn0_eff = _signal_levels(el, truth, config, jammers, spoof_on, spoof_gain)

    named: list[tuple[str, ScintillationSource]] = [(f"window{i}", w) for i, w in enumerate(scintillation)]
    if bubbles is not None:
        named.append(("bubbles", bubbles))
    ipp_lat, ipp_lon, chi = pierce_points(truth.lat_rad[:, None], truth.lon_rad[:, None], az, np.maximum(el, 0.0))
    sources = [
        (name, src, slant_s4(src.vertical_s4(t, local_h, ipp_lat, ipp_lon), chi), src.active(t, local_h))
        for name, src in named
    ]
    links = _track_links(prns, el, visible, cn0_eff, sources, t, config, seed, lambda f: report(0.9 * f))

    outage = np.zeros(n_t, dtype=bool)
    for w in outages:
        outage |= (t >= w.start_s) & (t < w.end_s)
    used = links.tracked & ~outage[:, None]
    n_used = used.sum(axis=1)
    dops = dop(az, el, used)
    valid = ~outage & (n_used >= _MIN_SATS) & (dops.pdop <= config.max_pdop)

    budget = _budget(local_h, config)
    errors, variance = _pseudorange_errors(prns, used, links.dll_sigma_m, budget, config, seed)
    clock_rng = generator(seed, "gnss.clock")
    clock_bias_s, clock_drift = clock_rng.normal(0.0, _CLOCK_BIAS_SIGMA_S), clock_rng.normal(0.0, _CLOCK_DRIFT_SIGMA)
    clock_m = _C_MPS * (clock_bias_s + clock_drift * t)
    rho = range_m + clock_m[:, None] + errors
    rate = _range_rates(almanac, gps_tow, truth, spoofer) + _C_MPS * clock_drift
    for s, prn in enumerate(prns):
        rate[:, s] += links.rate_sigma_mps[:, s] * generator(seed, f"gnss.doppler.{_link_name(prn)}").standard_normal(
            n_t
        )
    if spoofer is not None:
        rho += _spoof_shift_m(spoofer, truth, sat, range_m)

    state = np.full((n_t, 4), np.nan)
    geodetic = np.full((n_t, 3), np.nan)
    vel = np.full((n_t, 3), np.nan)
    cov_ned = np.full((n_t, 3, 3), np.nan)
    cov_white = np.full((n_t, 3, 3), np.nan)
    cov_vel = np.full((n_t, 3, 3), np.nan)
    gain_ned = np.zeros((n_t, 3, len(prns)))
    v = np.flatnonzero(valid)
    if v.size:
        x, cov, gain = _wls(sat[v], rho[v], np.where(used[v], 1.0 / variance[v], 0.0))
        state[v] = x
        geodetic[v] = np.stack(ecef_to_geodetic(x[:, :3]), axis=-1)
        r_fix = ned_rotation(geodetic[v, 0], geodetic[v, 1])
        r_fix_t = np.swapaxes(r_fix, -1, -2)
        cov_ned[v] = r_fix @ cov[:, :3, :3] @ r_fix_t
        gain_ned[v] = r_fix @ gain[:, :3, :]
        white = np.where(used[v], links.dll_sigma_m[v], 0.0) ** 2
        cov_white[v] = np.einsum("vis,vs,vjs->vij", gain_ned[v], white, gain_ned[v])
        rate_weight = np.where(used[v], 1.0 / links.rate_sigma_mps[v] ** 2, 0.0)
        sat_vel = _satellite_velocities(almanac, gps_tow[v])
        xv, cv = _velocity_wls(sat[v] - x[:, None, :3], sat_vel, rate[v], rate_weight)
        vel[v] = np.einsum("vij,vj->vi", r_fix, xv[:, :3])
        cov_vel[v] = r_fix @ cv[:, :3, :3] @ r_fix_t

    jam_loss = np.max(np.where(visible, cn0 - cn0_eff, 0.0), axis=1, initial=0.0)
    s4_max = np.max(np.where(visible, links.s4, 0.0), axis=1, initial=0.0)
    phases = _phases(outage, spoof_on, jam_loss, s4_max)
    report(0.95)

    prn_array = np.array(prns)
    terms = [
        (f"gnss.{name}.{_link_name(prn)}", tau, s, sigma) for name, sigma, tau in budget for s, prn in enumerate(prns)
    ]

    def correlated(k: int) -> tuple[tuple[str, ...], tuple[float, ...], FloatArray]:
        """The correlated terms of epoch ``k``: keys, correlation times, NED gains (K, 3)."""
        if not valid[k]:
            return (), (), np.zeros((0, 3))
        on = [(key, tau, gain_ned[k, :, s] * sigma[k]) for key, tau, s, sigma in terms if used[k, s]]
        return tuple(o[0] for o in on), tuple(o[1] for o in on), np.array([o[2] for o in on])

    epochs = []
    for k in range(n_t):
        keys, taus, gains = correlated(k)
        epochs.append(
            GnssEpoch(
                t_s=float(t[k]),
                valid=bool(valid[k]),
                phase=phases[k],
                lat_rad=float(geodetic[k, 0]),
                lon_rad=float(geodetic[k, 1]),
                alt_m=float(geodetic[k, 2]),
                v_ned_mps=_readonly(vel[k]),
                cov_ned_m2=_readonly(cov_ned[k]),
                n_tracked=int(n_used[k]),
                pdop=float(dops.pdop[k]),
                hdop=float(dops.hdop[k]),
                prns=tuple(prn_array[visible[k]].tolist()),
                cn0_dbhz=tuple(links.cn0_dbhz[k, visible[k]].tolist()),
                s4=tuple(links.s4[k, visible[k]].tolist()),
                tracked=tuple(used[k, visible[k]].tolist()),
                clock_bias_m=float(state[k, 3]),
                cov_white_ned_m2=_readonly(cov_white[k]),
                error_keys=keys,
                error_tau_s=taus,
                error_gain_ned_m=_readonly(gains),
                cov_vel_ned_m2=_readonly(cov_vel[k]),
            )
        )
    report(1.0)
    return epochs
