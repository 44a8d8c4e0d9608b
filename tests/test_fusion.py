"""The INS/EKF: mechanisation with perfect data, consistency, outages, gating, latency replay, spoofing.

All on one JSBSim flight near Sao Jose dos Campos (400 m, 45 m/s, five 1.8 km legs with right
turns: about 185 s). GNSS is synthetic here: truth + white noise with the stated covariance
(horizontal 1.5 m, vertical 3 m, velocity 0.1 m/s per axis, 5 Hz), sampled on the truth grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Literal

import numpy as np
import pytest
from scipy.stats import chi2

from harness.flight.jsbsim_flight import Waypoint, fly_waypoints
from harness.flight.trajectory import Trajectory
from harness.fusion import (
    ErrorTerm,
    FilterConfig,
    Measurement,
    NavSolution,
    StreamingFilter,
    VisionGuard,
    baro_measurements,
    navigation_error,
    nees,
    perturbed_init,
    run_filter,
)
from harness.fusion.strapdown import X_SIZE, ned_offset, offset_geodetic
from harness.rng import generator
from harness.sensors.baro import simulate_baro
from harness.sensors.imu import GRADES, ImuData, ImuGrade, simulate_imu

LAT0 = math.radians(-23.2)
LON0 = math.radians(-45.9)
R_EARTH = 6371000.0
GNSS_SIGMA_M = np.array([1.5, 1.5, 3.0])
GNSS_VEL_SIGMA_MPS = 0.1
GNSS_RATE_HZ = 5.0

# Figures reached when these bounds were set (for the record, not asserted):
DRIFT_60S_M = 0.5  # perfect IMU, INS only: at most 0.13 m after 60 s from any start
OUTAGE_S = (40.0, 160.0)  # 120 s without GNSS right after the first turn: errors <= 2.2 sigma, 0.35 km at the end


@pytest.fixture(scope="module")
def truth() -> Trajectory:
    lat, lon = LAT0, LON0
    wps = [Waypoint(lat, lon, 400.0)]
    for course_deg in (45.0, 135.0, 225.0, 315.0, 45.0):
        c = math.radians(course_deg)
        lat += 1800.0 * math.cos(c) / R_EARTH
        lon += 1800.0 * math.sin(c) / (R_EARTH * math.cos(lat))
        wps.append(Waypoint(lat, lon, 400.0))
    return fly_waypoints(wps, 45.0).trajectory


def gnss(
    truth: Trajectory,
    seed: int,
    *,
    outage: tuple[float, float] | None = None,
    drag: tuple[float, float, float] | None = None,
) -> list[Measurement]:
    """Synthetic 5 Hz GNSS position + velocity; ``drag`` = (start s, accel m/s^2, max speed m/s) toward 70 deg."""
    rng = generator(seed, "test.gnss")
    step = round(truth.rate_hz() / GNSS_RATE_HZ)
    heading = math.radians(70.0)
    u = np.array([math.cos(heading), math.sin(heading), 0.0])
    out = []
    for i in range(0, len(truth), step):
        t = float(truth.t_s[i])
        noise_p = rng.standard_normal(3) * GNSS_SIGMA_M
        noise_v = rng.standard_normal(3) * GNSS_VEL_SIGMA_MPS
        if outage is not None and outage[0] <= t < outage[1]:
            continue
        offset, speed = 0.0, 0.0
        if drag is not None and t > drag[0]:
            t0, acc, vmax = drag
            ramp = min(t - t0, vmax / acc)
            speed = acc * ramp
            offset = 0.5 * acc * ramp**2 + vmax * (t - t0 - ramp)
        pos = offset_geodetic(
            float(truth.lat_rad[i]), float(truth.lon_rad[i]), float(truth.alt_m[i]), noise_p + offset * u
        )
        out.append(Measurement(t, t, "gnss", np.array(pos), np.diag(GNSS_SIGMA_M**2)))
        vel = truth.v_ned_mps[i] + noise_v + speed * u
        out.append(Measurement(t, t, "gnss_vel", vel, np.eye(3) * GNSS_VEL_SIGMA_MPS**2))
    return out


def vision(truth: Trajectory, seed: int, latency_s: float, sigma_m: float = 5.0) -> list[Measurement]:
    """2 Hz horizontal fixes (truth + noise), captured off the IMU grid, arriving ``latency_s`` later."""
    rng = generator(seed, "test.vision")
    out = []
    for t in np.arange(1.013, truth.duration_s - 1.0, 0.5):
        p = truth.at(float(t))
        n = rng.standard_normal(2) * sigma_m
        lat, lon, _ = offset_geodetic(p.lat_rad, p.lon_rad, p.alt_m, np.array([n[0], n[1], 0.0]))
        out.append(Measurement(float(t), float(t) + latency_s, "vision", np.array([lat, lon]), np.eye(2) * sigma_m**2))
    return out


def sigmas(sol: NavSolution) -> np.ndarray:
    """Standard deviations (K, 15) of the solution's error states."""
    return np.sqrt(np.einsum("kii->ki", sol.cov))


def horizontal_error(sol: NavSolution, truth: Trajectory) -> np.ndarray:
    e = navigation_error(sol, truth)
    return np.hypot(e[:, 0], e[:, 1])


def ins(truth: Trajectory, grade: str | ImuGrade, seed: int, rate_hz: float = 200.0) -> ImuData:
    return simulate_imu(truth, grade, rate_hz, seed=seed)


def run(
    truth: Trajectory, seed: int, measurements: Sequence[Measurement], config: FilterConfig | None = None
) -> NavSolution:
    """Industrial IMU, start perturbed within the config's initial sigmas."""
    config = config or FilterConfig()
    init = perturbed_init(truth.at(0.0), config, generator(seed, "test.init"))
    return run_filter(ins(truth, "industrial", seed), measurements, init, config)


@pytest.fixture(scope="module")
def nominal(truth: Trajectory) -> NavSolution:
    return run(truth, 0, gnss(truth, 0))


# ------------------------------------------------------------------ mechanisation


@pytest.mark.parametrize("rate_hz", [200.0, 400.0])
def test_perfect_imu_drifts_less_than_half_a_metre_in_60_s(truth: Trajectory, rate_hz: float) -> None:
    """Truth resampled without errors, INS only, from the true state at four starts (in turns too).

    Validates gravity, Earth rate, transport rate and sign conventions against JSBSim: reached
    0.1 m and 3 mm/s after 60 s from every start.
    """
    imu = ins(truth, "ideal", 0, rate_hz)
    for t0 in (0.0, 30.0, 55.0, 85.0):
        flt = StreamingFilter(imu, truth.at(t0), FilterConfig())
        flt.advance_to(t0 + 60.0)
        est = flt.estimate().pose
        p = truth.at(est.t_s)
        err = ned_offset(est.lat_rad, est.lon_rad, est.alt_m, p.lat_rad, p.lon_rad, p.alt_m)
        assert est.t_s == pytest.approx(t0 + 60.0)
        assert np.linalg.norm(err) < DRIFT_60S_M, (t0, err)
        assert np.linalg.norm(p.v_ned_mps - est.v_ned_mps) < 0.02, t0


def test_bias_compensation_with_known_biases(truth: Trajectory) -> None:
    """Large constant biases, estimates set to them: the same drift as with a perfect IMU (0.1 m; 2 km
    if left uncompensated)."""
    biased = replace(GRADES["ideal"], gyro_turn_on_sigma=0.01, accel_turn_on_sigma=0.5)
    imu = ins(truth, biased, 4)
    assert np.abs(imu.gyro_turn_on_rps).max() > 0.005  # about 0.5 deg/s: 30 deg a minute if uncompensated
    flt = StreamingFilter(imu, truth.at(30.0), init_bias=(imu.accel_turn_on_mps2, imu.gyro_turn_on_rps))
    flt.advance_to(90.0)
    est = flt.estimate().pose
    p = truth.at(est.t_s)
    err = ned_offset(est.lat_rad, est.lon_rad, est.alt_m, p.lat_rad, p.lon_rad, p.alt_m)
    assert np.linalg.norm(err) < DRIFT_60S_M


# ------------------------------------------------------------------ INS + GNSS


def test_ins_gnss_industrial_errors_within_three_sigma(truth: Trajectory, nominal: NavSolution) -> None:
    e = navigation_error(nominal, truth)
    ratio = np.abs(e[:, :6]) / sigmas(nominal)[:, :6]
    assert np.mean(ratio > 3.0, axis=0).max() < 0.01  # per axis: at most 1 % of outputs beyond 3 sigma
    assert np.sqrt(np.mean(e[:, :2] ** 2)) < 0.5  # horizontal RMS about 0.2 m
    accepted = [u.accepted for u in nominal.updates if u.kind == "gnss"]
    assert np.mean(accepted) > 0.97  # the 99 % gate lets nominal GNSS through
    assert all(u.nis >= 0.0 and u.dof == 3 for u in nominal.updates)


def test_average_nees_inside_the_95_percent_band(truth: Trajectory) -> None:
    """Five Monte-Carlo runs (IMU, GNSS noise and initial errors all redrawn), nominal GNSS.

    Reached: position 2.7, velocity 2.8, navigation (9 states) 7.5 against 3, 3 and 9; the ensemble
    average is inside the band at 93-98 % of the output times.
    """
    n_runs = 5
    runs = [run(truth, seed, gnss(truth, seed)) for seed in range(1, 1 + n_runs)]
    for block, dof in (("position", 3), ("velocity", 3), ("navigation", 9)):
        per_time = np.mean([nees(sol, truth, block) for sol in runs], axis=0)
        lo, hi = chi2.ppf([0.025, 0.975], n_runs * dof) / n_runs
        assert lo < per_time.mean() < hi, (block, per_time.mean())
        inside = np.mean((per_time > lo) & (per_time < hi))
        assert inside > 0.85, (block, inside)


def test_outage_error_stays_within_three_sigma(truth: Trajectory) -> None:
    t0, t1 = OUTAGE_S
    sol = run(truth, 2, gnss(truth, 2, outage=OUTAGE_S))
    e = navigation_error(sol, truth)
    sig = sigmas(sol)
    during = (sol.t_s >= t0) & (sol.t_s < t1)
    assert np.all(np.abs(e[during, :3]) < 3.0 * sig[during, :3])
    end = np.searchsorted(sol.t_s, t1) - 1
    start = np.searchsorted(sol.t_s, t0)
    assert sig[end, 0] > 50.0 * sig[start, 0]  # the covariance grew with the outage (0.2 m -> ~300 m)
    assert np.hypot(*e[end, :2]) > 50.0  # and so did the error
    assert np.hypot(*e[-1, :2]) < 2.0  # GNSS back: re-converged (no spurious gating or spoofing flag)
    assert not any(u.reason == "spoofing" for u in sol.updates)


def test_gate_rejects_a_50_sigma_outlier_and_resets_after_repeated_rejections(truth: Trajectory) -> None:
    clean = gnss(truth, 3)
    bad_index = next(i for i, m in enumerate(clean) if m.kind == "gnss" and m.t_capture_s >= 80.0)
    m = clean[bad_index]
    jump = np.array([50.0 * GNSS_SIGMA_M[0], 0.0, 0.0])

    def moved(g: Measurement) -> Measurement:
        lat, lon, h = offset_geodetic(float(g.value[0]), float(g.value[1]), float(g.value[2]), jump)
        return Measurement(g.t_capture_s, g.t_arrival_s, "gnss", np.array([lat, lon, h]), g.cov)

    outlier = moved(m)
    with_outlier = run(truth, 3, [*clean[:bad_index], outlier, *clean[bad_index + 1 :]])
    without = run(truth, 3, [*clean[:bad_index], *clean[bad_index + 1 :]])
    record = next(u for u in with_outlier.updates if u.kind == "gnss" and u.t_capture_s == m.t_capture_s)
    assert record.reason == "gated" and not record.accepted
    assert record.nis > 2000.0  # about 50^2
    np.testing.assert_allclose(with_outlier.lat_rad, without.lat_rad, rtol=0, atol=1e-13)  # no trace in the state

    # a persistent 75 m jump: gated 4 times, then the 5th resets onto it
    jumped = [moved(g) if g.kind == "gnss" and g.t_capture_s >= 80.0 else g for g in clean]
    sol = run(truth, 3, jumped, FilterConfig(spoof_kinds=()))
    reasons = [u.reason for u in sol.updates if u.kind == "gnss" and u.t_capture_s >= 80.0][:6]
    assert reasons == ["gated", "gated", "gated", "gated", "reset", "accepted"]


def shifted(m: Measurement, north_m: float, east_m: float) -> Measurement:
    """A vision fix moved by (north, east) metres."""
    lat, lon, _ = offset_geodetic(float(m.value[0]), float(m.value[1]), 400.0, np.array([north_m, east_m, 0.0]))
    return replace(m, value=np.array([lat, lon]))


def vision_reasons(truth: Trajectory, offsets: Sequence[tuple[float, float]], t0: float = 80.0) -> list[str]:
    """INS + baro + 2 Hz vision (5 m); the fixes from ``t0`` on moved by ``offsets`` in turn (then clean)."""
    fixes = vision(truth, 10, 0.0)
    first = next(i for i, m in enumerate(fixes) if m.t_capture_s >= t0)
    for j, (dn, de) in enumerate(offsets):
        fixes[first + j] = shifted(fixes[first + j], dn, de)
    sol = run_filter(
        ins(truth, "industrial", 10), [*baro_measurements(simulate_baro(truth, seed=10)), *fixes], truth.at(0.0)
    )
    return [u.reason for u in sol.updates if u.kind == "vision" and u.t_capture_s >= t0][: len(offsets)]


def test_vision_reacquires_only_after_three_mutually_consistent_rejected_fixes(truth: Trajectory) -> None:
    """A persistent 60 m offset (as a diverged filter would see the truth): gated twice, the third
    consistent fix is applied, the next ones pass the gate. Offsets that disagree restart the chain:
    a, a, then b from there on reacquires on the third b."""
    a, b = (60.0, 0.0), (0.0, 60.0)
    assert vision_reasons(truth, [a] * 6) == ["gated", "gated", "reacquired", "accepted", "accepted", "accepted"]
    assert vision_reasons(truth, [a, a] + [b] * 5) == ["gated"] * 4 + ["reacquired", "accepted", "accepted"]


def test_inconsistent_wrong_vision_fixes_never_capture_the_filter(truth: Trajectory) -> None:
    """Ten wrong fixes 60 m off in scattered directions (each pair > 9.21 apart in Mahalanobis terms):
    every one is gated, none resets the filter, which the old count rule (reset on the 5th) did."""
    angles = np.radians(np.arange(10) * 137.5)
    offsets = [(60.0 * math.cos(a), 60.0 * math.sin(a)) for a in angles]
    reasons = vision_reasons(truth, [*offsets, (0.0, 0.0)])
    assert reasons == ["gated"] * 10 + ["accepted"]


# ------------------------------------------------------------------ latency


def test_late_vision_fixes_replayed_equal_instant_ones_and_beat_naive_application(truth: Trajectory) -> None:
    """INS + baro + 2 Hz visual fixes (5 m), no GNSS: a 0.4 s pipeline latency, replayed, changes nothing.

    Applied naively at arrival, each fix is 18 m stale (45 m/s x 0.4 s): the error is several times larger.
    """
    imu = ins(truth, "industrial", 5)
    baro = baro_measurements(simulate_baro(truth, seed=5))

    def filtered(latency_s: float, mode: Literal["replay", "naive"] = "replay") -> StreamingFilter:
        flt = StreamingFilter(imu, truth.at(0.0), FilterConfig(latency_mode=mode))
        for m in [*baro, *vision(truth, 5, latency_s)]:
            flt.add(m)
        flt.advance_to(flt.end_s)
        return flt

    instant, late, naive = filtered(0.0), filtered(0.4), filtered(0.4, "naive")
    a, b = instant.estimate(), late.estimate()
    assert b.pose.lat_rad == pytest.approx(a.pose.lat_rad, abs=1e-14)  # 1e-14 rad: 0.06 micrometres
    assert b.pose.lon_rad == pytest.approx(a.pose.lon_rad, abs=1e-14)
    np.testing.assert_allclose(b.pose.v_ned_mps, a.pose.v_ned_mps, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.cov, a.cov, rtol=1e-9, atol=1e-15)
    late_log = [u for u in late.solution().updates if u.kind == "vision"]
    assert np.mean([u.accepted for u in late_log]) > 0.97
    assert all(abs(u.t_apply_s - u.t_capture_s) <= 0.01 + 1e-9 for u in late_log)  # applied at capture

    err_late = horizontal_error(late.solution(), truth)[100:]  # after 10 s
    err_naive = horizontal_error(naive.solution(), truth)[100:]
    rms_late, rms_naive = np.sqrt(np.mean(err_late**2)), np.sqrt(np.mean(err_naive**2))
    assert rms_late < 5.0
    assert rms_naive > 3.0 * rms_late


def test_fix_older_than_the_replay_window_is_stale(truth: Trajectory) -> None:
    imu = ins(truth, "industrial", 6)
    fix = vision(truth, 6, 0.0)[10]
    old = Measurement(fix.t_capture_s, fix.t_capture_s + 20.0, "vision", fix.value, fix.cov)
    sol = run_filter(imu, [old], truth.at(0.0), FilterConfig(replay_window_s=15.0))
    assert [u.reason for u in sol.updates] == ["stale"]


# ------------------------------------------------------------------ spoofing


def test_spoofing_monitor_catches_a_slow_drag_that_passes_every_gate(truth: Trajectory) -> None:
    """0.05 m/s^2 drag-off from 60 s (up to 2 m/s): the windowed monitor flags it within 15 s, before the
    true horizontal error reaches 5 m (reached: 8 s, 1-2 m); per-epoch gating alone follows the spoofer."""
    start = 60.0
    spoofed = gnss(truth, 7, drag=(start, 0.05, 2.0))
    watched = run(truth, 7, spoofed)
    blind = run(truth, 7, spoofed, FilterConfig(spoof_kinds=()))

    assert start < watched.spoof_detected_s < start + 15.0
    i = np.searchsorted(watched.t_s, watched.spoof_detected_s)
    assert horizontal_error(watched, truth)[i] < 5.0
    after = [u for u in watched.updates if u.kind == "gnss" and u.t_capture_s > watched.spoof_detected_s]
    assert after and after[0].reason == "spoofing"

    during = [u for u in blind.updates if u.kind == "gnss" and u.t_capture_s > start]
    assert np.mean([u.accepted for u in during]) > 0.97  # nearly every spoofed epoch passes its gate
    assert math.isnan(blind.spoof_detected_s)
    assert horizontal_error(blind, truth)[-1] > 100.0  # dragged off with the spoofer


def test_a_spoofer_taking_over_as_gnss_returns_is_caught_once_the_monitor_has_settled(truth: Trajectory) -> None:
    """The price of the settle after an outage: a drag-off that starts the moment GNSS returns (the
    same 0.05 m/s^2 up to 2 m/s as above) is not watched for ``spoof_settle_s``, so it is flagged
    only after the settle (within 15 s of its end), and the true error when flagged is that longer
    drag (about 20 to 35 m, against under 5 m mid-flight). The settle costs little: without it the
    monitor is held off anyway while the prediction is less certain than GNSS, then needs a full
    window, and the drag needs time to build (measured: flagged at 77.8 s without the settle, 79.8 s
    with it). It is still caught, and GNSS excluded from then on. (As mid-flight, GNSS is
    readmitted 10 to 25 s later, once the coasting INS can no longer tell the drag from its own drift,
    and the estimate then follows the spoofer: the spoofing-drag scenario's INS + GNSS row.)"""
    config = FilterConfig()
    returned = 50.0
    spoofed = gnss(truth, 7, outage=(30.0, returned), drag=(returned, 0.05, 2.0))
    watched = run(truth, 7, spoofed)
    settled = returned + config.spoof_settle_s
    assert settled < watched.spoof_detected_s < settled + 15.0
    error = horizontal_error(watched, truth)
    i = np.searchsorted(watched.t_s, watched.spoof_detected_s)
    assert 10.0 < error[i] < 50.0
    after = [u for u in watched.updates if u.kind == "gnss" and u.t_capture_s > watched.spoof_detected_s]
    assert after and all(u.reason == "spoofing" for u in after[:25])  # 5 s of 5 Hz positions excluded
    unsettled = run(truth, 7, spoofed, FilterConfig(spoof_settle_s=0.0))
    assert returned < unsettled.spoof_detected_s < watched.spoof_detected_s < unsettled.spoof_detected_s + 5.0


def test_no_spoofing_flag_on_nominal_gnss(nominal: NavSolution) -> None:
    assert math.isnan(nominal.spoof_detected_s)
    assert not any(u.reason == "spoofing" for u in nominal.updates)


# ------------------------------------------------------------------ configurations and API


def test_baro_bias_is_a_state_and_baro_is_used_beside_gnss(truth: Trajectory) -> None:
    """INS + baro holds the height; with GNSS the baro readings are applied too, each source with its own
    error model (the baro bias a Gauss-Markov state), and the vertical error stays within its sigma."""
    imu = ins(truth, "industrial", 8)
    baro = simulate_baro(truth, seed=8)
    alone = run_filter(imu, baro_measurements(baro), truth.at(0.0))
    e = navigation_error(alone, truth)
    assert np.abs(e[:, 2]).max() < 4.0 * baro.total_sigma_m
    assert np.mean([u.accepted for u in alone.updates]) > 0.97  # the 99 % gate: about 1 % gated
    assert 0.8 < np.mean([u.nis for u in alone.updates]) < 1.2  # 1 dof, 4600 readings
    both = run_filter(imu, [*gnss(truth, 8), *baro_measurements(baro)], truth.at(0.0))
    baro_log = [u for u in both.updates if u.kind == "baro"]
    assert np.mean([u.accepted for u in baro_log]) > 0.97
    assert 0.5 < np.mean([u.nis for u in baro_log]) < 1.5  # 1 dof
    e, sig = navigation_error(both, truth), sigmas(both)
    assert np.mean(np.abs(e[:, 2]) > 3.0 * sig[:, 2]) < 0.01
    assert sig[-1, 2] < sigmas(alone)[-1, 2]  # GNSS calibrates the baro bias: better than either alone


def test_streaming_estimate_between_epochs(truth: Trajectory) -> None:
    """The pose asked at a frame time between epochs is extrapolated to that time."""
    imu = ins(truth, "industrial", 9)
    flt = StreamingFilter(imu, truth.at(0.0))
    for m in gnss(truth, 9):
        flt.add(m)
    flt.advance_to(50.013)
    est = flt.estimate()
    assert flt.time_s == pytest.approx(50.0)
    assert est.pose.t_s == pytest.approx(50.013)
    p = truth.at(50.013)
    err = ned_offset(est.pose.lat_rad, est.pose.lon_rad, est.pose.alt_m, p.lat_rad, p.lon_rad, p.alt_m)
    assert np.hypot(err[0], err[1]) < 1.5
    assert est.horizontal_sigma_m == pytest.approx(math.sqrt(np.linalg.eigvalsh(est.cov[:2, :2])[-1]))
    assert 0.05 < est.horizontal_sigma_m < 1.0
    np.testing.assert_allclose(est.pose.f_body_mps2, p.f_body_mps2, atol=0.5)


def test_deterministic_and_streaming_matches_batch(truth: Trajectory, nominal: NavSolution) -> None:
    again = run(truth, 0, gnss(truth, 0))
    np.testing.assert_array_equal(again.lat_rad, nominal.lat_rad)
    np.testing.assert_array_equal(again.cov, nominal.cov)
    assert again.updates == nominal.updates
    config = FilterConfig()
    flt = StreamingFilter(ins(truth, "industrial", 0), perturbed_init(truth.at(0.0), config, generator(0, "test.init")))
    for m in gnss(truth, 0):
        flt.add(m)
    for t in np.arange(0.0, truth.duration_s, 0.37):  # frame by frame
        flt.advance_to(float(t))
    flt.advance_to(flt.end_s)
    np.testing.assert_array_equal(flt.solution().lon_rad, nominal.lon_rad)


def test_measurement_validation() -> None:
    with pytest.raises(ValueError, match=r"\(2,\) value and \(2, 2\) covariance"):
        Measurement(1.0, 1.0, "vision", np.zeros(3), np.eye(2))
    with pytest.raises(ValueError, match="unknown measurement kind"):
        Measurement(1.0, 1.0, "lidar", np.zeros(1), np.eye(1))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="precedes capture"):
        Measurement(2.0, 1.0, "baro", np.zeros(1), np.eye(1))


def test_init_must_be_an_epoch(truth: Trajectory) -> None:
    imu = ins(truth, "ideal", 0)
    with pytest.raises(ValueError, match="not an epoch"):
        StreamingFilter(imu, truth.at(0.007))


def test_vision_fix_is_predicted_with_the_attitude_it_was_computed_with(truth: Trajectory) -> None:
    """A fix computed with an attitude that differs from the state's by delta (as after a replay) is
    predicted shifted by the lever arm h (delta x d): 0.01 rad about north at ~400 m is ~4 m east."""
    from harness.fusion.ekf import _Queued
    from harness.fusion.strapdown import X_DCM, rotation_matrix

    flt = StreamingFilter(ins(truth, "ideal", 0), truth.at(0.0), FilterConfig())
    flt.advance_to(5.0)
    x = flt._x
    c_state = x[X_DCM].reshape(3, 3)
    value = np.array([x[0], x[1]])

    def innovation(extra: dict) -> np.ndarray:
        m = Measurement(flt.time_s, flt.time_s, "vision", value, np.eye(2), extra)
        y, h = flt._innovation(_Queued(0, m, flt._epoch, 0.0))
        assert abs(h[1, 6]) == pytest.approx(float(x[2]), rel=0.05)  # the fix observes attitude (lever h)
        return y

    base = innovation({})
    np.testing.assert_allclose(innovation({"c_nb_used": c_state}), base, atol=1e-9)
    delta = np.array([0.01, 0.0, 0.0])  # state = exp([delta x]) used
    shifted = innovation({"c_nb_used": rotation_matrix(-delta) @ c_state})
    height = float(x[2])
    assert shifted[1] - base[1] == pytest.approx(height * 0.01, rel=0.05)  # east
    assert abs(shifted[0] - base[0]) < 0.05 * height * 0.01


# ------------------------------------------------------------------ the vision guard, a reset after an outage


def _offset_fixes(truth: Trajectory, start_s: float, north_m: float) -> list[Measurement]:
    """The 2 Hz vision fixes of :func:`vision`, those captured from ``start_s`` on moved ``north_m`` north."""
    return [shifted(m, north_m, 0.0) if m.t_capture_s >= start_s else m for m in vision(truth, 11, 0.0)]


def _guarded(truth: Trajectory, measurements: Sequence[Measurement], guard: VisionGuard | None) -> NavSolution:
    flt = StreamingFilter(ins(truth, "industrial", 11), truth.at(0.0), FilterConfig(), vision_guard=guard)
    for m in measurements:
        flt.add(m)
    flt.advance_to(flt.end_s)
    return flt.solution()


def test_a_vision_update_the_guard_refuses_leaves_no_trace_and_keeps_its_chain(truth: Trajectory) -> None:
    """INS + baro + vision fixes, 80 m off from 60 s: without a guard the third wrong one re-acquires. A
    guard that refuses every update from 60 s to 70 s turns the fixes the gate would apply into "estimate
    separated" (the state is the one without them); the chain is kept, so the first fix after 70 s
    re-acquires at once."""
    baro = baro_measurements(simulate_baro(truth, seed=11))
    fixes = _offset_fixes(truth, 60.0, 80.0)
    asked: list[tuple[float, tuple[float, float], tuple[float, float], np.ndarray]] = []

    def refuse_60_to_70(t_s: float, before: tuple[float, float], after: tuple[float, float], cov: np.ndarray) -> bool:
        if t_s >= 60.0:
            asked.append((t_s, before, after, cov.copy()))
        return not 60.0 <= t_s < 70.0

    free = _guarded(truth, [*baro, *fixes], None)
    guarded = _guarded(truth, [*baro, *fixes], refuse_60_to_70)
    assert [u.reason for u in free.updates if u.kind == "vision" and u.t_capture_s >= 60.0][:4] == [
        "gated",
        "gated",
        "reacquired",
        "accepted",
    ]
    log = [(u.t_capture_s, u.reason) for u in guarded.updates if u.kind == "vision" and u.t_capture_s >= 60.0]
    refused = [r for t, r in log if t < 70.0]
    assert refused[:2] == ["gated", "gated"] and set(refused[2:]) == {"estimate separated"}
    assert next(r for t, r in log if t >= 70.0) == "reacquired"
    # refused updates leave the state as if the wrong fixes had not come
    right_only = _guarded(truth, [*baro, *(m for m in fixes if m.t_capture_s < 60.0)], None)
    i = int(np.searchsorted(guarded.t_s, 69.9))
    assert guarded.lat_rad[i] == right_only.lat_rad[i] and guarded.lon_rad[i] == right_only.lon_rad[i]
    # the guard is asked with the estimate before and after the update, which the wrong fix moves north,
    # and the horizontal covariance before it (a few metres: the filter was tracking good fixes)
    t_s, before, after, cov = asked[0]
    assert 60.0 < t_s < 62.0
    assert ned_offset(before[0], before[1], 0.0, after[0], after[1], 0.0)[0] > 20.0
    i = int(np.searchsorted(right_only.t_s, t_s))
    np.testing.assert_allclose(cov, right_only.pos_cov[i, 0:2, 0:2], rtol=0.2)
    assert 0.5 < math.sqrt(cov[0, 0]) < 5.0


def test_the_spoofing_monitor_settles_after_an_outage_but_watches_through_a_jump(truth: Trajectory) -> None:
    """When GNSS returns after an outage the state jumps to it, so the innovations that follow are not
    white: the monitor empties its windows and sits out for ``spoof_settle_s`` (cross-date-formello seed 1
    flagged GNSS 0.6 s after it returned, INS + GNSS included; on cross-date-ucayali seed 2 a reset as
    GNSS returned was followed by a false alarm: GNSS returning 112 m away, gated then reset to,
    settles too). A persistent 112 m jump at 80 s while GNSS is in use (four gated positions, then a
    reset) is no resumption: the monitor keeps its full windows through the reset, and the jump raises
    no alarm (a drag-off that jumps is caught: the next test)."""
    settle = FilterConfig().spoof_settle_s
    jump = np.array([75.0 * GNSS_SIGMA_M[0], 0.0, 0.0])
    measurements = []
    for m in gnss(truth, 3):
        if m.kind == "gnss" and m.t_capture_s >= 80.0:
            lat, lon, h = (float(v) for v in m.value)
            m = replace(m, value=np.array(offset_geodetic(lat, lon, h, jump)))
        measurements.append(m)
    flt = StreamingFilter(ins(truth, "industrial", 3), truth.at(0.0), FilterConfig())
    for m in measurements:
        flt.add(m)
    flt.advance_to(80.9)
    reasons = [u.reason for u in flt.solution().updates if u.kind == "gnss" and u.t_capture_s >= 80.0]
    assert reasons == ["gated", "gated", "gated", "gated", "reset"]
    flt.advance_to(82.0)
    assert len(flt._book.windows[1]) == FilterConfig().spoof_window  # still watching, full window
    flt.advance_to(flt.end_s)
    assert math.isnan(flt.solution().spoof_detected_s)

    returned = StreamingFilter(ins(truth, "industrial", 3), truth.at(0.0), FilterConfig())
    for m in gnss(truth, 3, outage=(40.0, 70.0)):
        returned.add(m)
    returned.advance_to(70.0 + settle - 0.3)
    assert returned._book.windows == ((), ())
    returned.advance_to(70.0 + settle + 2.0)
    assert 5 <= len(returned._book.windows[1]) <= 12
    assert math.isnan(returned.solution().spoof_detected_s)

    # GNSS returning 112 m away is gated, then reset to: that reset ends an outage and starts the settle
    jumped = StreamingFilter(ins(truth, "industrial", 3), truth.at(0.0), FilterConfig())
    for m in gnss(truth, 3, outage=(40.0, 70.0)):
        if m.kind == "gnss" and m.t_capture_s >= 70.0:
            lat, lon, h = (float(v) for v in m.value)
            m = replace(m, value=np.array(offset_geodetic(lat, lon, h, jump)))
        jumped.add(m)
    jumped.advance_to(70.9)
    reasons = [u.reason for u in jumped.solution().updates if u.kind == "gnss" and u.t_capture_s >= 70.0]
    assert reasons == ["gated", "gated", "gated", "gated", "reset"]
    jumped.advance_to(70.8 + settle - 0.3)
    assert jumped._book.windows == ((), ())
    jumped.advance_to(70.8 + settle + 2.0)
    assert 5 <= len(jumped._book.windows[1]) <= 12


def test_a_drag_off_that_jumps_the_gnss_position_is_still_caught(truth: Trajectory) -> None:
    """The drag-off of the first spoofing test (0.05 m/s^2 from 60 s) with a 30 m position step at 63 s:
    the step is gated, then reset to. Were a reset of GNSS in use to restart the settle, every jump
    would blind the monitor for 20 s; measured on the spoofing-drag scenario (session 12), vision
    fixes pulling against the drag caused three resets in 9 s, the monitor never completed a window
    and the SVR row followed the spoofer to 224 m. Here it is flagged within 15 s of the drag's start
    (reached: 71.8 s), before the true error reaches 5 m (never flagged, without the rule)."""
    start = 60.0
    spoofed = []
    for m in gnss(truth, 7, drag=(start, 0.05, 2.0)):
        if m.kind == "gnss" and m.t_capture_s >= start + 3.0:
            lat, lon, h = (float(v) for v in m.value)
            m = replace(m, value=np.array(offset_geodetic(lat, lon, h, np.array([30.0, 0.0, 0.0]))))
        spoofed.append(m)
    watched = run(truth, 7, spoofed)
    assert start < watched.spoof_detected_s < start + 15.0
    i = np.searchsorted(watched.t_s, watched.spoof_detected_s)
    assert horizontal_error(watched, truth)[i] < 5.0


def test_with_gnss_in_use_a_vision_fix_calibrates_its_own_errors_and_leaves_the_navigation_to_gnss(
    truth: Trajectory,
) -> None:
    """2 Hz fixes 6 m north of the truth (a map registration error of 5 m per axis, as error states), GNSS
    until an outage at 40 s. While GNSS is in use the fixes are "calibrating": the navigation estimate and
    its covariance are those of INS + GNSS alone (to rounding), and the registration state learns the offset;
    in the outage the fixes navigate, corrected by it. With vision_with_gnss = "navigate" they move the
    navigation estimate while GNSS is in use, and so do fixes finer than GNSS (0.3 m) by default."""
    outage = (40.0, 100.0)
    terms = (
        ErrorTerm("map.registration.north", 3600.0, np.array([5.0, 0.0])),
        ErrorTerm("map.registration.east", 3600.0, np.array([0.0, 5.0])),
    )
    fixes = [replace(shifted(m, 6.0, 0.0), errors=terms) for m in vision(truth, 4, 0.0, 2.0) if m.t_capture_s < 100.0]
    sensors = gnss(truth, 3, outage=outage)

    def flown(measurements: Sequence[Measurement], config: FilterConfig) -> tuple[NavSolution, float]:
        flt = StreamingFilter(ins(truth, "industrial", 3), truth.at(0.0), config)
        for m in measurements:
            flt.add(m)
        flt.advance_to(outage[0] - 0.1)
        i = flt._book.errors.index.get("map.registration.north")
        north = math.nan if i is None else float(flt._x[X_SIZE + i]) * 5.0
        flt.advance_to(flt.end_s)
        return flt.solution(), north

    alone, _ = flown(sensors, FilterConfig())
    calibrated, north = flown([*sensors, *fixes], FilterConfig())
    navigated, _ = flown([*sensors, *fixes], FilterConfig(vision_with_gnss="navigate"))
    before = alone.t_s < outage[0] - 0.2
    # equal to rounding (the matrix products run over more states): 1e-12 rad is 6 micrometres
    np.testing.assert_allclose(calibrated.lat_rad[before], alone.lat_rad[before], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(calibrated.cov[before], alone.cov[before], rtol=1e-9, atol=1e-15)
    assert 4.0 < north < 8.0  # the 6 m offset, learnt against GNSS
    reasons = {(u.t_capture_s < outage[0], u.reason) for u in calibrated.updates if u.kind == "vision"}
    assert (True, "calibrating") in reasons and (False, "accepted") in reasons and (True, "accepted") not in reasons
    moved = np.abs(navigated.lat_rad[before] - alone.lat_rad[before]).max() * R_EARTH
    assert moved > 0.03  # 0.08 m: most of the offset goes to the registration state there too
    in_outage = (alone.t_s > outage[0] + 20.0) & (alone.t_s < outage[1])
    assert np.median(horizontal_error(calibrated, truth)[in_outage]) < 3.0  # the fixes' 6 m offset taken out
    fine = [m for m in vision(truth, 5, 0.0, 0.3) if m.t_capture_s < outage[0]]  # finer than the 1.5 m GNSS
    finer, _ = flown([*sensors, *fine], FilterConfig())
    fine_reasons = {u.reason for u in finer.updates if u.kind == "vision"}
    assert "accepted" in fine_reasons and "calibrating" not in fine_reasons  # they navigate
