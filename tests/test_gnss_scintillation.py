"""Scintillation: Cornell-model statistics, Conker jitter, lock logic, bubbles and pierce points."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import signal, stats

from harness.rng import generator
from harness.sensors.gnss import BubbleField, ReceiverConfig, simulate_receiver
from harness.sensors.gnss.scintillation import (
    CHIP_LENGTH_M,
    CSM_RATE_HZ,
    ScintillationWindow,
    _run_length,
    butterworth_cutoff_hz,
    combine_s4,
    csm_field,
    dll_sigma_m,
    dll_var_chips2,
    pierce_points,
    pll_phase_var_rad2,
    pll_sigma_rad,
    pll_thermal_var_rad2,
    reacquisition_time_s,
    rice_k,
    slant_s4,
    track_lock,
)

from .test_gnss_receiver import LAT0_DEG, LON0_DEG, level_flight

HOUR_SAMPLES = int(3600 * CSM_RATE_HZ)
RECORDS = 10  # independent one-hour records per (S4, tau0) case
CASES = [(s4, tau0) for s4 in (0.3, 0.6, 0.9) for tau0 in (0.3, 1.0)]


@pytest.mark.parametrize(("s4", "tau0"), CASES, ids=[f"s4={s}-tau0={t}" for s, t in CASES])
def test_csm_field_has_its_s4_unit_power_and_1_over_e_correlation_at_tau0(s4: float, tau0: float) -> None:
    """Ten independent one-hour records per case (made here, not in a fixture, so that mutation
    testing maps the test to the field's code): each record's measured S4 within 5 % of the asked one;
    the mean power over the records within 0.02 of 1 (one hour holds too few fades at S4 = 0.9,
    tau0 = 1 s: sd 2 %); each record's autocorrelation at tau0 within 0.03 of 1/e."""
    lag = round(tau0 * CSM_RATE_HZ)
    powers = []
    for k in range(RECORDS):
        z = csm_field(s4, tau0, HOUR_SAMPLES, generator(k, f"test.csm.{s4}.{tau0}"))
        intensity = np.abs(z) ** 2
        assert intensity.std() / intensity.mean() == pytest.approx(s4, rel=0.05)
        powers.append(intensity.mean())
        xi = z - z.mean()
        rho = np.real(np.vdot(xi[:-lag], xi[lag:])) / np.real(np.vdot(xi, xi))
        assert rho == pytest.approx(math.exp(-1.0), abs=0.03)
    assert np.mean(powers) == pytest.approx(1.0, abs=0.02)


def _unit_field_written_out(n: int, tau0_s: float, rng: np.random.Generator) -> np.ndarray:
    """The module doc's recipe, step by step: circular white noise at 8 sub-samples per 50 Hz output
    sample, a 2nd-order Butterworth low-pass at beta / (sqrt(2) pi tau0) (cutoff given as a fraction
    of Nyquist), 10 tau0 of run-in dropped, the sub-samples averaged, and the result divided by the
    filter-and-average chain's noise gain (the sum of its squared impulse response, taken over
    40 tau0, where it has decayed below 1e-30)."""
    fs = 50.0 * 8
    b, a = signal.butter(2, 1.23964643681047 / (math.sqrt(2.0) * math.pi * tau0_s) / (fs / 2.0))
    warm = math.ceil(10.0 * tau0_s * fs)
    white = rng.standard_normal(2 * (warm + 8 * n)).view(np.complex128) / math.sqrt(2.0)
    averaged = signal.lfilter(b, a, white)[warm:].reshape(n, 8).mean(axis=1)
    impulse = np.zeros(math.ceil(40.0 * tau0_s * fs))
    impulse[0] = 1.0
    response = np.convolve(signal.lfilter(b, a, impulse), np.full(8, 1.0 / 8.0))
    return averaged / math.sqrt(np.sum(response**2))


@pytest.mark.parametrize("tau0", [0.3, 1.0])
def test_csm_field_is_the_documented_recipe_sample_by_sample(tau0: float) -> None:
    """Same generator, same draws: the field equals the recipe written out above to 1e-9 (the gain's
    longer sum adds < 1e-12; the rest is round-off), scaled by the Rice split for S4 = 0.6."""
    s4 = 0.6
    scatter = 1.0 / (1.0 + float(rice_k(s4)))
    want = math.sqrt(1.0 - scatter) + math.sqrt(scatter) * _unit_field_written_out(400, tau0, generator(3, "recipe"))
    np.testing.assert_allclose(csm_field(s4, tau0, 400, generator(3, "recipe")), want, rtol=0.0, atol=1e-9)


def test_csm_deep_fade_probability_matches_rice() -> None:
    z = csm_field(0.8, 0.3, HOUR_SAMPLES, generator(0, "test.csm.fades"))
    p = np.mean(np.abs(z) ** 2 < 10.0**-1.5)
    k = float(rice_k(0.8))
    assert k == pytest.approx(1.5)
    exact = stats.ncx2.cdf(2.0 * (k + 1.0) * 10.0**-1.5, 2, 2.0 * k)
    assert exact == pytest.approx(0.018, abs=5e-4)
    assert p == pytest.approx(0.018, abs=0.004)


def test_csm_without_scintillation_is_exactly_one() -> None:
    quiet = csm_field(0.0, 0.5, 1000, generator(0, "x"))
    assert quiet.dtype == np.complex128 and np.array_equal(quiet, np.ones(1000))
    untouched = generator(0, "x")
    csm_field(np.zeros(1000), 0.5, 1000, untouched)  # no scintillation anywhere: no random numbers drawn
    assert untouched.standard_normal() == generator(0, "x").standard_normal()
    s4 = np.r_[np.zeros(500), np.full(500, 0.5)]
    z = csm_field(s4, 0.5, 1000, generator(0, "x"))
    assert np.array_equal(z[:500], np.ones(500)) and np.std(np.abs(z[500:])) > 0.1


def test_rice_k_and_cutoff() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # S4 = 0 divides by zero on the way to K = inf: silently
        assert rice_k([0.0, 1.0, 1.5]).tolist() == [math.inf, 0.0, 0.0]
    k = rice_k(np.array([0.2, 0.5, 0.9]))
    assert np.sqrt((1 + 2 * k) / (1 + k) ** 2) == pytest.approx([0.2, 0.5, 0.9])  # Rice S4 from K
    assert butterworth_cutoff_hz(1.0) == pytest.approx(1.23964643681047 / (math.sqrt(2) * math.pi))


def test_conker_thermal_limits_at_45_dbhz() -> None:
    assert math.degrees(float(pll_sigma_rad(45.0, 0.0))) == pytest.approx(1.02, abs=0.005)
    assert float(dll_sigma_m(45.0, 0.0)) == pytest.approx(0.825, abs=0.001)
    assert abs(CHIP_LENGTH_M - 293.05) < 0.01


@pytest.mark.parametrize("jitter", [pll_sigma_rad, dll_sigma_m], ids=["pll", "dll"])
def test_conker_monotone_and_lost_at_s4_0707(jitter) -> None:
    s4 = np.linspace(0.0, 0.7, 36)
    cn0 = np.linspace(25.0, 50.0, 26)
    grid = jitter(cn0[:, None], s4[None, :])
    assert np.all(np.isfinite(grid))
    assert np.all(np.diff(grid, axis=1) > 0.0)  # worse with S4
    assert np.all(np.diff(grid, axis=0) < 0.0)  # better with C/N0
    assert np.all(np.isinf(jitter(40.0, np.array([0.707, 0.75, 0.9, 1.0]))))


def test_lock_rules_fade_length_and_reacquisition() -> None:
    dt = 1.0 / CSM_RATE_HZ
    n = 1000
    never = np.zeros(n, dtype=bool)
    short = never.copy()
    short[100:114] = True  # 0.28 s below 26 dB-Hz
    assert track_lock(never, short, dt, generator(0, "r")).all()
    long_fade = never.copy()
    long_fade[100:117] = True  # 0.34 s
    locked = track_lock(never, long_fade, dt, generator(0, "r"))
    lost = np.flatnonzero(~locked)
    assert lost[0] == 100 + 15  # lost once the fade has lasted more than 0.3 s
    assert 1.0 - 1e-9 <= (lost[-1] + 1 - 117) * dt <= 5.0 + dt  # reacquired 1..5 s after recovery
    hard = never.copy()
    hard[300] = True
    assert np.flatnonzero(~track_lock(hard, never, dt, generator(0, "r")))[0] == 300
    assert not track_lock(~never, never, dt, generator(0, "r")).any()


def test_reacquisition_delays_are_lognormal_around_2_s() -> None:
    dt = 1.0 / CSM_RATE_HZ
    hard = np.zeros(200_000, dtype=bool)
    hard[::2000] = True  # a loss every 40 s
    locked = track_lock(hard, np.zeros_like(hard), dt, generator(1, "r"))
    starts = np.flatnonzero(~locked & np.r_[True, locked[:-1]])
    ends = np.flatnonzero(~locked & np.r_[locked[1:], True])
    assert starts.size == 100
    delays = (ends - starts) * dt  # lost run minus the one bad sample
    assert np.median(delays) == pytest.approx(2.0, abs=0.15)
    assert delays.min() >= 1.0 - 1e-9 and delays.max() <= 5.0 + dt


def test_pierce_points_and_slant_scaling() -> None:
    lat, lon = math.radians(LAT0_DEG), math.radians(LON0_DEG)
    ilat, ilon, chi = pierce_points(lat, lon, np.array([0.0, math.pi / 2]), np.array([math.pi / 2, math.radians(10)]))
    assert (float(ilat[0]), float(ilon[0]), float(chi[0])) == pytest.approx((lat, lon, 0.0), abs=1e-9)
    assert float(ilon[1]) > lon and float(ilat[1]) == pytest.approx(lat, abs=0.01)
    assert math.degrees(float(chi[1])) == pytest.approx(69.0, abs=0.5)
    assert slant_s4(0.2, chi).tolist() == pytest.approx([0.2, 0.2 / math.cos(float(chi[1])) ** 0.9])
    assert slant_s4(0.5, chi[1]) == 1.0
    assert combine_s4([[0.0, 0.5], [0.0, 0.5]]).tolist() == pytest.approx([0.0, math.sqrt(1.25**2 - 1)])


def test_bubble_climatology_timing_and_drift() -> None:
    field = BubbleField()
    assert field.envelope([20.0, 20.75, 22.0, 24.25, 1.5, 2.0, 12.0]).tolist() == pytest.approx(
        [0.0, 0.5, 1.0, 0.5, 0.0, 0.0, 0.0]
    )
    ref = np.array([[field.ref_lat_rad]]), np.array([[field.ref_lon_rad]])
    at = [float(field.vertical_s4(np.zeros(1), np.array([h]), *ref)[0, 0]) for h in (21.9, 22.0, 22.1)]
    assert at[1] == pytest.approx(field.peak_s4) and at[0] < at[1] and at[2] < at[1]
    speeds = np.diff(field.drift_m([20.5, 20.5 + 1 / 60, 25.5 - 1 / 60, 25.5])) / 60.0
    assert speeds[0] == pytest.approx(150.0, abs=0.5) and speeds[2] == pytest.approx(60.0, abs=0.5)
    # an eastward drift: a point 100 km east of the reference sees the band later
    east = ref[1] + 100e3 / ((6371e3 + 350e3) * math.cos(field.ref_lat_rad))
    later = [float(field.vertical_s4(np.zeros(1), np.array([h]), ref[0], east)[0, 0]) for h in (22.0, 22.2)]
    assert later[1] > later[0]


def test_evening_bubble_over_sjc_removes_several_links_at_once() -> None:
    """A strong summer night over Sao Jose dos Campos, 20:58 to 21:10 local: geometry picks the links."""
    flight = level_flight(720.0, v_ned_mps=(0.0, 30.0, 0.0))
    timing = {"start_gps_tow_s": (20.0 + 58.0 / 60.0 + 3.0) * 3600.0, "local_time_offset_h": -3.0}
    quiet = simulate_receiver(flight, ReceiverConfig(), 11, **timing)
    night = simulate_receiver(flight, ReceiverConfig(), 11, bubbles=BubbleField(), **timing)
    assert all(all(e.tracked) and e.valid for e in quiet)
    lost = np.array([len(e.prns) - e.n_tracked for e in night])
    assert lost.max() >= 3
    assert any(not e.valid for e in night)
    for e in night:  # every link at S4 >= 0.707 is out; links without scintillation stay in
        for s4, tracked in zip(e.s4, e.tracked, strict=True):
            if s4 >= 0.707:
                assert not tracked


def test_scintillation_window_is_on_inside_its_half_open_span_everywhere() -> None:
    w = ScintillationWindow(10.0, 20.0, 0.6, tau0_s=0.3)
    t = np.array([9.99, 10.0, 15.0, 19.99, 20.0])
    hours = np.zeros(5)
    assert w.active(t, hours).tolist() == [False, True, True, True, False]
    ipp = np.zeros((5, 4))
    s4 = w.vertical_s4(t, hours, ipp, ipp + 1.0)
    assert s4.shape == (5, 4)
    np.testing.assert_array_equal(s4, np.array([0.0, 0.6, 0.6, 0.6, 0.0])[:, None] * np.ones((1, 4)))
    assert w.tau0_s == 0.3 and ScintillationWindow(0.0, 1.0, 0.0).tau0_s == 0.5
    ScintillationWindow(0.0, 1.0, 1.0)  # the bounds are allowed
    for bad in ((5.0, 5.0, 0.5, 0.5), (0.0, 1.0, 1.01, 0.5), (0.0, 1.0, -0.01, 0.5), (0.0, 1.0, 0.5, 0.0)):
        with pytest.raises(ValueError, match="need end_s > start_s, 0 <= s4 <= 1, tau0_s > 0"):
            ScintillationWindow(*bad)


def _pierce_point_by_ray(lat: float, lon: float, az: float, el: float, height_m: float) -> tuple[float, float, float]:
    """An independent reference: the line of sight as a 3-D ray from a receiver on a sphere of radius
    6371 km, cut with the sphere 350 km higher; latitude and longitude of the cut, and the angle
    between the ray and the shell's vertical there (the zenith angle chi)."""
    r_earth = 6371e3
    up = np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
    east = np.array([-math.sin(lon), math.cos(lon), 0.0])
    north = np.cross(up, east)
    ray = math.cos(el) * (math.sin(az) * east + math.cos(az) * north) + math.sin(el) * up
    start = r_earth * up
    b = float(start @ ray)  # |start + s ray| = r_earth + height_m, the root with s > 0
    s = -b + math.sqrt(b * b - (r_earth**2 - (r_earth + height_m) ** 2))
    point = start + s * ray
    vertical = point / np.linalg.norm(point)
    return math.asin(vertical[2]), math.atan2(vertical[1], vertical[0]), math.acos(float(vertical @ ray))


@pytest.mark.parametrize("lat_deg", [-23.2, 0.0, 51.5])
def test_pierce_points_equal_the_ray_through_the_shell(lat_deg: float) -> None:
    """Every azimuth quadrant, low to high elevation, north and south of the equator: the thin-shell
    formulas against the 3-D ray (1e-9 rad is 6 mm on the shell, far below any use of it)."""
    lat, lon = math.radians(lat_deg), math.radians(-45.9)
    az = np.radians([0.0, 35.0, 100.0, 180.0, 215.0, 300.0])
    el = np.radians([10.0, 25.0, 45.0, 60.0, 15.0, 80.0])
    for height_m in (350e3, 450e3):
        got = pierce_points(lat, lon, az, el, height_m)
        want = np.array([_pierce_point_by_ray(lat, lon, a, e, height_m) for a, e in zip(az, el, strict=True)])
        np.testing.assert_allclose(np.column_stack(got), want, rtol=0.0, atol=1e-9)


def test_bubble_field_is_active_only_while_its_envelope_is_above_zero() -> None:
    field = BubbleField()
    hours = np.array([20.4, 20.5, 20.51, 22.0, 25.49, 25.5, 26.0, 12.0])
    assert field.active(np.zeros(hours.size), hours).tolist() == [False, False, True, True, True, False, False, False]


def test_conker_jitter_terms_are_the_closed_forms() -> None:
    """At S4 = 0.5 and 35 dB-Hz (c = 10^3.5 Hz), with the receiver's loops (PLL: Bn 10 Hz, 10 ms, 3rd
    order; DLL: Bn 1 Hz, 20 ms, 0.5-chip spacing), Conker et al. (2003) eqs. written out:
    PLL thermal Bn (1 + 1 / (2 eta c (1 - 2 S4^2))) / (c (1 - S4^2)); DLL Bn d (1 + 1 / (eta c
    (1 - 2 S4^2))) / (2 c (1 - S4^2)) chips^2; phase pi T / (k fn^(p-1) sin((2k + 1 - p) pi / (2k))),
    T = 0.01 S4^2 rad^2/Hz, fn = Bn / (2 pi r_k) with Kaplan's r_1, r_2, r_3 = 0.25, 0.53, 0.7845."""
    c, s4 = 10.0**3.5, 0.5
    one, two = 1.0 - s4**2, 1.0 - 2.0 * s4**2
    assert float(pll_thermal_var_rad2(35.0, s4)) == pytest.approx(
        10.0 * (1 + 1 / (0.02 * c * two)) / (c * one), rel=1e-12
    )
    assert float(dll_var_chips2(35.0, s4)) == pytest.approx(0.5 * (1 + 1 / (0.02 * c * two)) / (2 * c * one), rel=1e-12)
    for k, r_k, p in ((3, 0.7845, 2.5), (2, 0.53, 2.5), (1, 0.25, 1.5)):
        fn = 10.0 / (2.0 * math.pi * r_k)
        phase = math.pi * 0.01 * s4**2 / (k * fn ** (p - 1.0) * math.sin((2 * k + 1 - p) * math.pi / (2 * k)))
        assert float(pll_phase_var_rad2(s4, order=k, p=p)) == pytest.approx(phase, rel=1e-12)
    total = pll_thermal_var_rad2(35.0, s4) + pll_phase_var_rad2(s4)
    assert float(pll_sigma_rad(35.0, s4)) == pytest.approx(math.sqrt(float(total)), rel=1e-12)
    assert float(dll_sigma_m(35.0, s4)) == pytest.approx(math.sqrt(float(dll_var_chips2(35.0, s4))) * CHIP_LENGTH_M)


@pytest.mark.parametrize(("order", "p"), [(3, 1.0), (3, 6.0), (2, 4.0), (1, 2.0)])
def test_phase_variance_needs_a_slope_inside_one_to_twice_the_loop_order(order: int, p: float) -> None:
    with pytest.raises(ValueError, match=f"p={p} must lie in \\(1, {2 * order}\\) for a loop of order {order}"):
        pll_phase_var_rad2(0.3, order=order, p=p)
    inside = (1.0 + 2.0 * order) / 2.0
    assert np.isfinite(pll_phase_var_rad2(0.3, order=order, p=inside))


def test_stacked_screens_cap_at_one() -> None:
    assert combine_s4([[0.9], [0.9]]).tolist() == [1.0]  # sqrt(1.81^2 - 1) = 1.51 uncapped
    assert combine_s4([[0.3], [0.0]]).tolist() == pytest.approx([0.3], rel=1e-12)


def test_bubble_bands_have_their_width_at_half_maximum_and_repeat_every_spacing() -> None:
    """At the overhead time a band's core sits on the reference meridian: half the peak S4 at half the
    width east or west of it (the FWHM), the peak again one spacing away, and nothing half-way."""
    field = BubbleField()
    shell = (6371e3 + 350e3) * math.cos(field.ref_lat_rad)
    east_m = np.array([0.0, 75e3, -75e3, 800e3, 400e3])
    lon = field.ref_lon_rad + east_m / shell
    s4 = field.vertical_s4(np.zeros(1), np.array([22.0]), np.full((1, 5), field.ref_lat_rad), lon[None, :])[0]
    assert s4.tolist() == pytest.approx([0.9, 0.45, 0.45, 0.9, 0.0], abs=1e-9)


@pytest.mark.parametrize(
    "bad",
    [
        {"onset_h": 21.0},  # onset_h < peak_start_h
        {"peak_end_h": 25.5},  # peak_end_h < end_h
        {"end_h": 44.6},  # end_h <= onset_h + 24
        {"overhead_h": 20.4},
        {"overhead_h": 25.6},
        {"peak_s4": 1.01},
        {"peak_s4": -0.01},
        {"width_m": 0.0},
        {"spacing_m": 0.0},
        {"tau0_s": 0.0},
    ],
)
def test_bubble_field_rejects_inconsistent_settings(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="bubble"):
        BubbleField(**bad)


def test_bubble_field_accepts_its_limits() -> None:
    """Equal peak start and end, an end 24 h after onset, overhead at onset or end, S4 of 0 and 1."""
    BubbleField(peak_start_h=22.0, peak_end_h=22.0, end_h=44.5, overhead_h=20.5, peak_s4=1.0)
    BubbleField(overhead_h=25.5, peak_s4=0.0, width_m=0.5, spacing_m=0.5)  # any positive size


def test_jitter_at_loss_of_lock_is_inf_without_numpy_warnings() -> None:
    """S4 at and past 1/sqrt(2) divides by zero or a negative: the result is inf, silently."""
    s4 = np.array([0.5, 1.0 / math.sqrt(2.0), 0.8, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pll, dll = pll_thermal_var_rad2(35.0, s4), dll_var_chips2(35.0, s4)
    assert np.isfinite(pll[0]) and np.isfinite(dll[0]) and np.all(np.isinf(pll[1:])) and np.all(np.isinf(dll[1:]))


def test_jitter_sigmas_pass_every_loop_setting_on() -> None:
    """Non-default loops: each sigma is the square root of its variances with the same settings."""
    bn, eta, t1 = 15.0, 0.02, 0.03
    pll = pll_thermal_var_rad2(38.0, 0.4, bn, eta) + pll_phase_var_rad2(0.4, bn, t_at_s4_1_rad2_hz=t1)
    assert float(pll_sigma_rad(38.0, 0.4, bn, eta, t1)) == pytest.approx(math.sqrt(float(pll)), rel=1e-12)
    dll = dll_var_chips2(38.0, 0.4, 2.0, 0.01, 0.25)
    assert float(dll_sigma_m(38.0, 0.4, 2.0, 0.01, 0.25)) == pytest.approx(
        math.sqrt(float(dll)) * CHIP_LENGTH_M, rel=1e-12
    )
    assert float(dll) != pytest.approx(float(dll_var_chips2(38.0, 0.4, 2.0, 0.01)), rel=0.1)  # spacing matters


def test_bubble_night_wraps_past_midnight_and_its_drift_is_the_integrated_speed() -> None:
    """00:30 is 4 h after the 20:30 onset, 1.5 h into the 2.5 h fall (envelope 0.4), whether written
    0.5 or 24.5. The drift over the night is the integral of a speed falling linearly from 150 to
    60 m/s over the 5 h: (150 + 60) / 2 x 18000 s = 1890 km, frozen after the end."""
    field = BubbleField()
    assert field.envelope([0.5, 24.5]).tolist() == pytest.approx([0.4, 0.4], abs=1e-12)
    assert field.drift_m([25.5, 26.0, 2.0]).tolist() == pytest.approx([1.89e6] * 3, rel=1e-12)


def test_bubble_s4_scales_with_the_envelope_and_is_periodic_in_longitude() -> None:
    """At 20:45 (envelope 0.5) the band core, where the drift has carried it by then, has half the
    peak S4; a pierce point one full turn of longitude away sees the same S4."""
    field = BubbleField()
    shell = (6371e3 + 350e3) * math.cos(field.ref_lat_rad)
    core = field.ref_lon_rad + float(field.drift_m(20.75) - field.drift_m(field.overhead_h)) / shell
    lat = np.full((1, 3), field.ref_lat_rad)
    lon = np.array([[core, core + 2.0 * math.pi, core + 0.3 + 2.0 * math.pi]])
    s4 = field.vertical_s4(np.zeros(1), np.array([20.75]), lat, lon)[0]
    assert s4[0] == pytest.approx(0.45, abs=1e-9) and s4[1] == pytest.approx(0.45, abs=1e-9)
    assert s4[2] == pytest.approx(
        float(field.vertical_s4(np.zeros(1), np.array([20.75]), lat, lon - 2 * math.pi)[0, 2])
    )


def test_reacquisition_delays_are_clipped_to_one_to_five_seconds() -> None:
    """Log-normal, median 2 s, ln-sigma 0.35: P(> 5 s) = P(z > ln 2.5 / 0.35 = 2.62) = 0.44 % and
    P(< 1 s) = P(z < -1.98) = 2.4 %, so of 10000 draws about 44 sit at exactly 5 s and 239 at 1 s
    (bounds: 4 binomial sigmas)."""
    rng = generator(0, "reacq")
    delays = np.array([reacquisition_time_s(rng) for _ in range(10_000)])
    assert delays.min() == 1.0 and delays.max() == 5.0
    assert 44 - 4 * 6.6 < np.count_nonzero(delays == 5.0) < 44 + 4 * 6.6
    assert 239 - 4 * 15.3 < np.count_nonzero(delays == 1.0) < 239 + 4 * 15.3
    assert np.median(delays) == pytest.approx(2.0, abs=0.05)


def test_run_length_counts_the_trues_ending_at_each_sample() -> None:
    x = np.array([True, True, False, True, True, True, False, False, True])
    assert _run_length(x).tolist() == [1, 2, 0, 1, 2, 3, 0, 0, 1]


def test_lock_starts_lost_on_a_first_hard_loss_and_comes_back_after_exactly_the_drawn_delay() -> None:
    """A generator whose first delay is clipped to 1 s (50 steps at 50 Hz): lost at the hard loss and
    for exactly 50 good samples after it, locked again on the 51st."""
    dt = 1.0 / CSM_RATE_HZ
    seed = next(s for s in range(1000) if reacquisition_time_s(generator(s, "r")) == 1.0)
    hard = np.zeros(300, dtype=bool)
    hard[0] = True
    locked = track_lock(hard, np.zeros(300, dtype=bool), dt, generator(seed, "r"))
    assert np.flatnonzero(~locked).tolist() == list(range(51))
    hard = np.roll(hard, 1)  # the first loss at the second sample: locked at the first
    locked = track_lock(hard, np.zeros(300, dtype=bool), dt, generator(seed, "r"))
    assert np.flatnonzero(~locked).tolist() == list(range(1, 52))


def test_lock_never_returns_while_short_fades_keep_interrupting_the_good_signal() -> None:
    """After a hard loss, C/N0 dips too short to lose lock (2 samples every 40) never leave the 1 s of
    good signal a reacquisition needs (at least 50 samples): lost to the end."""
    dt = 1.0 / CSM_RATE_HZ
    hard = np.zeros(1000, dtype=bool)
    hard[100] = True
    low = np.zeros(1000, dtype=bool)
    low[120::40] = True
    low[121::40] = True
    locked = track_lock(hard, low, dt, generator(0, "r"))
    assert locked[:100].all() and not locked[100:].any()
