"""GNSS receiver: WLS fixes against their covariance, Doppler velocity, outages, spoofing drag, phases, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from harness.flight.trajectory import Trajectory
from harness.sensors.gnss import (
    GnssEpoch,
    Jammer,
    OutageWindow,
    ReceiverConfig,
    ScintillationWindow,
    Spoofer,
    simulate_receiver,
)
from harness.sensors.gnss.almanac import geodetic_to_ecef, ned_rotation
from harness.sensors.gnss.interference import spoof_offset_ned_m
from harness.sensors.gnss.receiver import range_rate_sigma_mps

LAT0_DEG, LON0_DEG = -23.2, -45.9
EARTH_R_M = 6378137.0
C_MPS = 299792458.0
DAY = {"start_gps_tow_s": 15 * 3600.0, "local_time_offset_h": -3.0}  # 12:00 local


def level_flight(
    duration_s: float,
    *,
    v_ned_mps: tuple[float, float, float] = (0.0, 45.0, 0.0),
    lat_deg: float = LAT0_DEG,
    lon_deg: float = LON0_DEG,
    alt_m: float = 600.0,
    rate_hz: float = 10.0,
) -> Trajectory:
    """A straight, level, constant-velocity truth trajectory (spherical small-distance kinematics)."""
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz
    lat = math.radians(lat_deg) + v_ned_mps[0] * t / EARTH_R_M
    lon = math.radians(lon_deg) + v_ned_mps[1] * t / (EARTH_R_M * math.cos(math.radians(lat_deg)))
    n = t.size
    zeros = np.zeros((n, 3))
    return Trajectory(t, lat, lon, np.full(n, alt_m), np.tile(v_ned_mps, (n, 1)), zeros, zeros, zeros)


def fix_error_ned(epoch: GnssEpoch, trajectory: Trajectory) -> np.ndarray:
    """Fix minus truth in NED at the truth position, m."""
    truth = trajectory.at(epoch.t_s)
    d = geodetic_to_ecef(epoch.lat_rad, epoch.lon_rad, epoch.alt_m) - geodetic_to_ecef(
        truth.lat_rad, truth.lon_rad, truth.alt_m
    )
    return ned_rotation(truth.lat_rad, truth.lon_rad) @ d


def _column(epochs: list[GnssEpoch], name: str) -> np.ndarray:
    return np.array([getattr(e, name) for e in epochs])


def test_fix_errors_match_the_wls_covariance() -> None:
    """Over independent runs (seed and time of day vary), NEES averages 3 and each NED axis 1."""
    flight = level_flight(0.2)
    n_runs = 200
    nees, axis = [], []
    for seed in range(n_runs):
        epoch = simulate_receiver(
            flight, ReceiverConfig(), seed, start_gps_tow_s=97.0 * seed, local_time_offset_h=-3.0
        )[0]
        assert epoch.valid and epoch.phase == "nominal"
        err = fix_error_ned(epoch, flight)
        nees.append(err @ np.linalg.solve(epoch.cov_ned_m2, err))
        axis.append(err**2 / np.diag(epoch.cov_ned_m2))
    lo, hi = stats.chi2.ppf([0.025, 0.975], 3 * n_runs) / n_runs
    assert lo < np.mean(nees) < hi
    lo1, hi1 = stats.chi2.ppf([0.005, 0.995], n_runs) / n_runs
    assert np.all((lo1 < np.mean(axis, axis=0)) & (np.mean(axis, axis=0) < hi1))


def test_epochs_fall_at_the_configured_rate_with_nominal_tracking() -> None:
    """The Doppler velocity fix matches its covariance (white: every epoch is an independent draw)."""
    flight = level_flight(20.0)
    epochs = simulate_receiver(flight, ReceiverConfig(rate_hz=5.0), 1, **DAY)
    assert len(epochs) == 101
    assert np.allclose(np.diff(_column(epochs, "t_s")), 0.2)
    assert all(e.valid and e.phase == "nominal" and all(e.tracked) and e.n_tracked == len(e.prns) for e in epochs)
    vel_err = np.array([e.v_ned_mps for e in epochs]) - np.array([0.0, 45.0, 0.0])
    nees = [err @ np.linalg.solve(e.cov_vel_ned_m2, err) for err, e in zip(vel_err, epochs, strict=True)]
    lo, hi = stats.chi2.ppf([0.005, 0.995], 3 * len(epochs)) / len(epochs)
    assert lo < np.mean(nees) < hi
    assert 0.02 < np.sqrt(epochs[0].cov_vel_ned_m2[0, 0]) < 0.1  # m/s: about 0.05 m/s per link at 45 dB-Hz


def test_fix_error_splits_into_white_tracking_and_correlated_terms() -> None:
    """cov = white + G^T G, one Gauss-Markov term per tracked link and budget term; when a link leaves
    the solution its terms leave too and the gains of the others change (the geometry did)."""
    flight = level_flight(30.0)
    epochs = simulate_receiver(flight, ReceiverConfig(), 2, outages=[OutageWindow(10.0, 11.0)], **DAY)
    config = ReceiverConfig()
    for e in epochs:
        if not e.valid:
            assert e.error_keys == () and e.error_gain_ned_m.shape == (0, 3)
            assert np.all(np.isnan(e.cov_white_ned_m2)) and np.all(np.isnan(e.cov_vel_ned_m2))
            continue
        g = e.error_gain_ned_m
        np.testing.assert_allclose(e.cov_white_ned_m2 + g.T @ g, e.cov_ned_m2, rtol=1e-9, atol=1e-12)
        assert len(e.error_keys) == 3 * e.n_tracked == len(e.error_tau_s)
        taus = dict(zip(e.error_keys, e.error_tau_s, strict=True))
        tracked = [p for p, t in zip(e.prns, e.tracked, strict=True) if t]
        assert taus[f"gnss.multipath.prn{tracked[0]:02d}"] == config.multipath_tau_s
        assert taus[f"gnss.iono.prn{tracked[0]:02d}"] == config.iono_tau_s
        assert np.trace(e.cov_white_ned_m2) < 0.3 * np.trace(e.cov_ned_m2)  # the budget dominates by day
    a = epochs[0]
    fewer = simulate_receiver(flight, ReceiverConfig(mask_rad=math.radians(15.0)), 2, **DAY)[0]
    assert fewer.valid and fewer.n_tracked < a.n_tracked
    shared = [k for k in fewer.error_keys if k in a.error_keys]
    assert shared
    i, j = fewer.error_keys.index(shared[0]), a.error_keys.index(shared[0])
    assert np.linalg.norm(fewer.error_gain_ned_m[i] - a.error_gain_ned_m[j]) > 0.05


def test_doppler_jitter_grows_with_scintillation_and_falls_with_cn0() -> None:
    """0.048 m/s at 45 dB-Hz (FLL, 2 Hz, 10 ms), monotone in S4 and C/N0, loss of lock at S4 >= 0.707."""
    config = ReceiverConfig()
    cn0 = np.array([30.0, 35.0, 40.0, 45.0])
    by_cn0 = range_rate_sigma_mps(cn0, np.zeros(4), config)
    assert by_cn0[-1] == pytest.approx(0.048, abs=0.002)
    assert np.all(np.diff(by_cn0) < 0.0)
    s4 = np.array([0.0, 0.2, 0.4, 0.6, 0.7])
    by_s4 = range_rate_sigma_mps(np.full(5, 40.0), s4, config)
    assert np.all(np.diff(by_s4) > 0.0)
    assert np.isinf(range_rate_sigma_mps(np.array([45.0]), np.array([0.707]), config)[0])


def test_outage_windows_invalidate_exactly_the_epochs_inside() -> None:
    flight = level_flight(60.0)
    windows = (OutageWindow(10.1, 20.5), OutageWindow(40.0, 40.3))
    epochs = simulate_receiver(flight, ReceiverConfig(), 2, outages=windows, **DAY)
    t = _column(epochs, "t_s")
    inside = np.zeros(t.size, dtype=bool)
    for w in windows:
        inside |= (t >= w.start_s) & (t < w.end_s)
    assert inside.sum() == 52 + 2
    assert np.array_equal(~_column(epochs, "valid"), inside)
    for e, out in zip(epochs, inside, strict=True):
        assert (e.phase == "outage") == out
        if out:
            assert e.n_tracked == 0 and not any(e.tracked) and math.isnan(e.lat_rad)
            assert np.all(np.isnan(e.v_ned_mps)) and np.all(np.isnan(e.cov_ned_m2))
            assert np.all(np.isnan(e.cov_vel_ned_m2))


def test_no_fix_below_four_satellites_or_above_the_pdop_limit() -> None:
    flight = level_flight(10.0)
    high_mask = simulate_receiver(flight, ReceiverConfig(mask_rad=math.radians(45.0)), 3, **DAY)
    assert all(e.n_tracked < 4 and not e.valid and math.isnan(e.pdop) for e in high_mask)
    nominal = simulate_receiver(flight, ReceiverConfig(), 3, **DAY)
    limit = float(np.median(_column(nominal, "pdop")))
    gated = simulate_receiver(flight, ReceiverConfig(max_pdop=limit), 3, **DAY)
    for e in gated:
        assert e.valid == (e.pdop <= limit)
    assert 0 < sum(e.valid for e in gated) < len(gated)


def test_spoofer_drags_fix_velocity_and_clock_consistently() -> None:
    """With no power advantage the noise is the same as without spoofer: the fix moves exactly by the drag."""
    flight = level_flight(300.0)
    spoofer = Spoofer(start_s=60.0, direction_rad=math.radians(30.0), power_advantage_db=0.0)
    clean = simulate_receiver(flight, ReceiverConfig(), 4, **DAY)
    spoofed = simulate_receiver(flight, ReceiverConfig(), 4, spoofer=spoofer, **DAY)
    t = _column(spoofed, "t_s")
    for a, b in zip(clean, spoofed, strict=True):
        assert b.valid and b.phase == ("spoofing" if b.t_s >= 60.0 else "nominal")
        if a.t_s < 60.0:
            assert (a.lat_rad, a.lon_rad, a.clock_bias_m) == (b.lat_rad, b.lon_rad, b.clock_bias_m)
    drag = np.array([fix_error_ned(b, flight) - fix_error_ned(a, flight) for a, b in zip(clean, spoofed, strict=True)])
    expected = spoof_offset_ned_m(spoofer, t)
    assert np.linalg.norm(expected[-1]) == pytest.approx(0.5 * 2.0**2 / 0.05 + 2.0 * (240.0 - 40.0))
    assert np.max(np.linalg.norm(drag - expected, axis=1)) < 0.01
    clock = _column(spoofed, "clock_bias_m") - _column(clean, "clock_bias_m")
    ramp = C_MPS * spoofer.clock_ramp_s_per_s * np.maximum(t - 60.0, 0.0)
    assert np.max(np.abs(clock - ramp)) < 0.01 and ramp[-1] > 2000.0
    dv = np.array([b.v_ned_mps - a.v_ned_mps for a, b in zip(clean, spoofed, strict=True)])
    # the Doppler fix is rotated to NED at each fix, 0.4 km apart at the end (6e-5 rad): its noise turns by ~1e-5 m/s
    drag_v = 2.0 * np.array([math.cos(math.radians(30.0)), math.sin(math.radians(30.0)), 0.0])
    np.testing.assert_allclose(dv[-1], drag_v, rtol=0, atol=1e-4)


def test_spoofed_signals_arrive_stronger() -> None:
    flight = level_flight(20.0)
    clean = simulate_receiver(flight, ReceiverConfig(), 4, **DAY)
    spoofed = simulate_receiver(flight, ReceiverConfig(), 4, spoofer=Spoofer(start_s=10.0), **DAY)
    for a, b in zip(clean, spoofed, strict=True):
        gain = np.array(b.cn0_dbhz) - np.array(a.cn0_dbhz)
        assert np.allclose(gain, 3.0 if a.t_s >= 10.0 else 0.0)
        assert np.trace(b.cov_ned_m2) <= np.trace(a.cov_ned_m2) + 1e-9


def test_phase_priority() -> None:
    flight = level_flight(60.0)
    far_east = math.radians(LON0_DEG) + 6000.0 / (EARTH_R_M * math.cos(math.radians(LAT0_DEG)))

    def jammer(start_s: float, end_s: float) -> Jammer:
        return Jammer(math.radians(LAT0_DEG), far_east, 0.0, power_w=0.1, start_s=start_s, end_s=end_s)

    epochs = simulate_receiver(
        flight,
        ReceiverConfig(),
        5,
        outages=[OutageWindow(10.0, 20.0)],
        scintillation=[ScintillationWindow(5.0, 61.0, s4=0.4)],
        jammers=[jammer(25.0, 35.0), jammer(45.0, 50.0)],
        spoofer=Spoofer(start_s=40.0, end_s=50.0),
        **DAY,
    )
    expected = [
        (0, 5, "nominal"),
        (5, 10, "scintillation"),
        (10, 20, "outage"),
        (20, 25, "scintillation"),
        (25, 35, "jamming"),
        (35, 40, "scintillation"),
        (40, 50, "spoofing"),
        (50, 61, "scintillation"),
    ]
    for e in epochs:
        label = next(p for a, b, p in expected if a <= e.t_s < b)
        assert e.phase == label, e.t_s


def test_jamming_and_evening_ionosphere_inflate_the_covariance() -> None:
    flight = level_flight(5.0)
    day = simulate_receiver(flight, ReceiverConfig(), 6, **DAY)[0]
    evening = simulate_receiver(flight, ReceiverConfig(), 6, start_gps_tow_s=23 * 3600.0, local_time_offset_h=-3.0)[0]
    near = math.radians(LON0_DEG) + 7000.0 / (EARTH_R_M * math.cos(math.radians(LAT0_DEG)))
    jammed = simulate_receiver(flight, ReceiverConfig(), 6, jammers=[Jammer(math.radians(LAT0_DEG), near)], **DAY)[0]
    assert jammed.phase == "jamming" and jammed.valid
    assert np.trace(jammed.cov_ned_m2) > 1.05 * np.trace(day.cov_ned_m2)
    assert np.trace(evening.cov_ned_m2) > 3.0 * np.trace(day.cov_ned_m2)
    assert np.trace(jammed.cov_vel_ned_m2) > 1.5 * np.trace(day.cov_vel_ned_m2)  # Doppler degrades with C/N0


def test_same_seed_same_epochs_different_seed_different_noise() -> None:
    flight = level_flight(30.0)
    kwargs = {"scintillation": [ScintillationWindow(0.0, 30.0, s4=0.3)], **DAY}
    a = simulate_receiver(flight, ReceiverConfig(), 7, **kwargs)
    b = simulate_receiver(flight, ReceiverConfig(), 7, **kwargs)
    c = simulate_receiver(flight, ReceiverConfig(), 8, **kwargs)
    for x, y in zip(a, b, strict=True):
        for name in GnssEpoch.__dataclass_fields__:
            u, v = np.asarray(getattr(x, name)), np.asarray(getattr(y, name))
            assert np.array_equal(u, v, equal_nan=u.dtype.kind == "f"), name
    assert np.nanmax(np.abs(_column(a, "lat_rad") - _column(c, "lat_rad"))) * EARTH_R_M > 1.0
    assert a[50].cn0_dbhz != c[50].cn0_dbhz


def test_adding_satellites_leaves_the_other_links_streams_unchanged() -> None:
    flight = level_flight(20.0)
    window = [ScintillationWindow(0.0, 20.0, s4=0.3)]
    gps = simulate_receiver(flight, ReceiverConfig(), 9, scintillation=window, **DAY)
    dense = simulate_receiver(
        flight, ReceiverConfig(constellation="gps-ed259+walker24"), 9, scintillation=window, **DAY
    )
    for a, b in zip(gps, dense, strict=True):
        assert len(b.prns) > len(a.prns) + 4
        shared = {p: c for p, c in zip(b.prns, b.cn0_dbhz, strict=True) if p in a.prns}
        assert tuple(shared[p] for p in a.prns) == a.cn0_dbhz
    assert np.median(_column(dense, "pdop")) < 0.8 * np.median(_column(gps, "pdop"))


def test_progress_reports_up_to_the_duration() -> None:
    calls: list[tuple[float, float]] = []
    simulate_receiver(level_flight(8.0), ReceiverConfig(), 1, progress=lambda d, n: calls.append((d, n)), **DAY)
    done = [d for d, _ in calls]
    assert calls[-1] == (8.0, 8.0) and done == sorted(done) and len(calls) > 10


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        ReceiverConfig(rate_hz=100.0)
    with pytest.raises(ValueError, match="unknown constellation"):
        ReceiverConfig(constellation="glonass")
    with pytest.raises(ValueError, match="end_s"):
        OutageWindow(5.0, 5.0)
