"""IMU and barometer models: grade numbers, Allan deviation, Gauss-Markov rate independence, turn-on bias."""

from __future__ import annotations

import math
from dataclasses import FrozenInstanceError, replace
from typing import Any

import numpy as np
import pytest

from harness.flight.trajectory import Trajectory
from harness.rng import generator
from harness.sensors.baro import simulate_baro
from harness.sensors.gauss_markov import first_order_recursion
from harness.sensors.imu import GRADES, ImuGrade, get_grade, recorded_imu, simulate_imu

DEG = math.pi / 180.0
G0 = 9.80665
LAT = math.radians(-23.2)
OMEGA_IE = 7.292115e-5


def static_trajectory(duration_s: float, alt_m: float = 400.0) -> Trajectory:
    """At rest, level, facing north: specific force -g (body z), gyros read the Earth rate."""
    t = np.array([0.0, duration_s])
    f = np.tile([0.0, 0.0, -9.788], (2, 1))
    w = np.tile([OMEGA_IE * math.cos(LAT), 0.0, -OMEGA_IE * math.sin(LAT)], (2, 1))
    zeros = np.zeros((2, 3))
    return Trajectory(t, np.full(2, LAT), np.full(2, -0.8), np.full(2, alt_m), zeros, zeros, f, w)


def only(grade: ImuGrade, **fields: float) -> ImuGrade:
    """``grade`` with every error term zero except ``fields`` (correlation times kept)."""
    kept = ("name", "gyro_bias_tau_s", "accel_bias_tau_s")
    zero: dict[str, Any] = {name: 0.0 for name in ImuGrade.__dataclass_fields__ if name not in kept}
    return replace(grade, **{**zero, **fields})


def allan_deviation(x: np.ndarray, rate_hz: float, tau_s: float) -> np.ndarray:
    """Overlapping Allan deviation of rate samples x (N, k) at averaging time tau_s."""
    m = round(tau_s * rate_hz)
    theta = np.cumsum(x, axis=0) / rate_hz
    d = theta[2 * m :] - 2.0 * theta[m:-m] + theta[: -2 * m]
    return np.sqrt(np.mean(d**2, axis=0) / (2.0 * tau_s**2))


# ------------------------------------------------------------------ registry


def test_registry_holds_the_reference_sheet_numbers() -> None:
    assert {"consumer", "industrial", "tactical"} <= set(GRADES)
    ind, tac, con = GRADES["industrial"], GRADES["tactical"], GRADES["consumer"]
    # white noise: ARW in deg/sqrt(h) = density (rad/s/sqrt(Hz)) * 60 / DEG; VRW in m/s/sqrt(h) = density * 60
    assert ind.gyro_noise_density * 60.0 / DEG == pytest.approx(1.2, rel=0.05)
    assert ind.accel_noise_density * 60.0 == pytest.approx(0.24, rel=0.01)
    assert (ind.gyro_bias_tau_s, ind.accel_bias_tau_s) == (1000.0, 300.0)
    assert tac.gyro_noise_density * 60.0 / DEG == pytest.approx(0.3)
    assert tac.accel_noise_density * 60.0 == pytest.approx(0.029)
    assert tac.gyro_bias_sigma * 0.617 * 3600.0 / DEG == pytest.approx(6.5)  # bias instability B = 0.617 sigma
    assert tac.accel_bias_sigma * 0.617 / (1e-3 * G0) == pytest.approx(0.1)
    assert con.gyro_noise_density / DEG == pytest.approx(0.005)
    assert con.accel_noise_density / (1e-6 * G0) == pytest.approx(400.0)
    # the consumer part has the large turn-on biases
    assert con.gyro_turn_on_sigma > ind.gyro_turn_on_sigma > tac.gyro_turn_on_sigma
    assert con.accel_turn_on_sigma > ind.accel_turn_on_sigma > tac.accel_turn_on_sigma
    with pytest.raises(FrozenInstanceError):
        ind.gyro_noise_density = 0.0  # type: ignore[misc]
    assert get_grade(ind) is ind
    with pytest.raises(ValueError, match="known grades: consumer, industrial, tactical"):
        get_grade("mems")


# ------------------------------------------------------------------ noise and biases


@pytest.mark.parametrize("name", ["consumer", "industrial", "tactical"])
def test_allan_deviation_at_one_second_matches_the_white_noise(name: str) -> None:
    """From a static 10 000 s record at 100 Hz, every axis of every grade (all error terms on)."""
    grade = GRADES[name]
    imu = simulate_imu(static_trajectory(10_000.0), name, 100.0, seed=3)
    gyro = allan_deviation(imu.w_body_rps, imu.rate_hz, 1.0)
    accel = allan_deviation(imu.f_body_mps2, imu.rate_hz, 1.0)
    np.testing.assert_allclose(gyro, grade.gyro_noise_density, rtol=0.05)
    np.testing.assert_allclose(accel, grade.accel_noise_density, rtol=0.05)


@pytest.mark.parametrize("rate_hz", [100.0, 400.0])
def test_gauss_markov_bias_is_rate_independent(rate_hz: float) -> None:
    """Steady-state sigma within 10 % and autocorrelation exp(-1) at one correlation time, at any rate.

    A 4 s correlation time (instead of the grades' 300-1000 s) lets one 4000 s record hold 1000 of them.
    """
    tau = 4.0
    grade = only(
        GRADES["industrial"],
        gyro_bias_sigma=1e-3,
        gyro_bias_tau_s=tau,
        accel_bias_sigma=0.05,
        accel_bias_tau_s=tau,
    )
    imu = simulate_imu(static_trajectory(4000.0), grade, rate_hz, seed=11)
    lag = round(tau * rate_hz)
    for bias, sigma in ((imu.gyro_bias_rps, 1e-3), (imu.accel_bias_mps2, 0.05)):
        np.testing.assert_allclose(bias.std(axis=0), sigma, rtol=0.10)
        rho = np.mean(bias[lag:] * bias[:-lag], axis=0) / bias.var(axis=0)
        np.testing.assert_allclose(rho, math.exp(-1.0), atol=0.06)


def test_gauss_markov_ensemble_sigma_of_the_real_grade() -> None:
    """Industrial gyro/accel instability (tau 1000 / 300 s), started stationary: sigma over 150 runs, 2 rates."""
    ind = GRADES["industrial"]
    grade = only(ind, gyro_bias_sigma=ind.gyro_bias_sigma, accel_bias_sigma=ind.accel_bias_sigma)
    short = static_trajectory(5.0)
    for rate in (100.0, 400.0):
        runs = [simulate_imu(short, grade, rate, seed=s) for s in range(150)]
        gyro = np.array([imu.gyro_bias_rps[-1] for imu in runs])
        accel = np.array([imu.accel_bias_mps2[-1] for imu in runs])
        assert gyro.std() == pytest.approx(ind.gyro_bias_sigma, rel=0.10)
        assert accel.std() == pytest.approx(ind.accel_bias_sigma, rel=0.10)


def test_turn_on_bias_is_constant_within_a_run_and_differs_between_runs() -> None:
    grade = only(GRADES["consumer"], gyro_turn_on_sigma=1e-3, accel_turn_on_sigma=0.3)
    traj = static_trajectory(60.0)
    a = simulate_imu(traj, grade, 200.0, seed=1)
    b = simulate_imu(traj, grade, 200.0, seed=2)
    for imu in (a, b):
        n = len(imu)
        np.testing.assert_allclose(
            imu.f_body_mps2 - traj.f_body_mps2[0], np.tile(imu.accel_turn_on_mps2, (n, 1)), atol=1e-12
        )
        np.testing.assert_allclose(
            imu.w_body_rps - traj.w_body_rps[0], np.tile(imu.gyro_turn_on_rps, (n, 1)), atol=1e-15
        )
        assert np.all(imu.accel_bias_mps2 == imu.accel_turn_on_mps2)
    assert not np.allclose(a.accel_turn_on_mps2, b.accel_turn_on_mps2)
    # with every term on, the bias is the turn-on part plus an instability of the grade's size
    full = simulate_imu(traj, "consumer", 200.0, seed=1)
    assert np.abs(full.gyro_bias_rps - full.gyro_turn_on_rps).max() < 5.0 * GRADES["consumer"].gyro_bias_sigma


def test_scale_factor_and_misalignment_multiply_the_truth() -> None:
    grade = only(GRADES["consumer"], gyro_scale_factor=0.01, gyro_misalignment_rad=0.01, accel_scale_factor=0.01)
    traj = static_trajectory(10.0)
    imu = simulate_imu(traj, grade, 50.0, seed=5)
    n = len(imu)
    np.testing.assert_allclose(imu.w_body_rps, np.tile(traj.w_body_rps[0] @ imu.gyro_matrix.T, (n, 1)), atol=1e-18)
    np.testing.assert_allclose(imu.f_body_mps2, np.tile(traj.f_body_mps2[0] @ imu.accel_matrix.T, (n, 1)), atol=1e-14)
    assert np.all(np.abs(np.diag(imu.gyro_matrix) - 1.0) > 0.0)
    off = imu.accel_matrix - np.diag(np.diag(imu.accel_matrix))
    assert np.all(off == 0.0)  # accel misalignment is zero in this grade


def test_resampling_is_linear_interpolation_of_the_truth() -> None:
    t = np.arange(0.0, 10.0 + 1e-9, 1.0 / 120.0)
    n = len(t)
    f = np.column_stack([np.sin(t), np.cos(t), -9.8 + 0.1 * t])
    w = np.column_stack([0.1 * t, np.zeros(n), np.full(n, 0.05)])
    z = np.zeros((n, 3))
    traj = Trajectory(t, np.full(n, LAT), np.full(n, -0.8), np.full(n, 400.0), z, z, f, w)
    imu = simulate_imu(traj, "ideal", 200.0, seed=0)
    assert len(imu) == 2001
    np.testing.assert_allclose(np.diff(imu.t_s), 1.0 / 200.0, rtol=1e-9)
    np.testing.assert_allclose(imu.f_body_mps2[:, 0], np.interp(imu.t_s, t, f[:, 0]), atol=1e-15)
    np.testing.assert_allclose(imu.w_body_rps[:, 0], 0.1 * imu.t_s, atol=1e-12)


def test_deterministic_with_named_streams() -> None:
    traj = static_trajectory(20.0)
    a = simulate_imu(traj, "industrial", 200.0, seed=9)
    b = simulate_imu(traj, "industrial", 200.0, seed=9)
    np.testing.assert_array_equal(a.f_body_mps2, b.f_body_mps2)
    np.testing.assert_array_equal(a.w_body_rps, b.w_body_rps)
    c = simulate_imu(traj, "industrial", 200.0, seed=10)
    assert not np.array_equal(a.f_body_mps2, c.f_body_mps2)
    # the accelerometer stream does not depend on the gyro's settings
    quiet_gyro = replace(GRADES["industrial"], gyro_noise_density=0.0, gyro_bias_sigma=0.0)
    d = simulate_imu(traj, quiet_gyro, 200.0, seed=9)
    np.testing.assert_array_equal(a.f_body_mps2, d.f_body_mps2)


def test_rejects_bad_rates() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        simulate_imu(static_trajectory(1.0), "tactical", 0.0, seed=0)
    with pytest.raises(ValueError, match="rate_hz"):
        simulate_baro(static_trajectory(1.0), rate_hz=math.nan, seed=0)


# ------------------------------------------------------------------ barometer


def test_baro_is_truth_plus_slow_bias_plus_noise() -> None:
    traj = static_trajectory(3000.0, alt_m=400.0)
    baro = simulate_baro(traj, rate_hz=25.0, noise_m=0.5, bias_sigma_m=2.0, bias_tau_s=5.0, seed=4)
    assert len(baro.t_s) == 75_001
    noise = baro.alt_m - 400.0 - baro.bias_m
    assert noise.std() == pytest.approx(0.5, rel=0.02)
    assert abs(noise.mean()) < 0.01
    assert baro.bias_m.std() == pytest.approx(2.0, rel=0.10)
    lag = round(5.0 * 25.0)
    rho = np.mean(baro.bias_m[lag:] * baro.bias_m[:-lag]) / baro.bias_m.var()
    assert rho == pytest.approx(math.exp(-1.0), abs=0.06)
    assert baro.total_sigma_m == pytest.approx(math.hypot(0.5, 2.0))
    again = simulate_baro(traj, rate_hz=25.0, noise_m=0.5, bias_sigma_m=2.0, bias_tau_s=5.0, seed=4)
    np.testing.assert_array_equal(baro.alt_m, again.alt_m)


def test_recorded_imu_is_resampled_by_linear_interpolation_with_unknown_errors() -> None:
    """A log's IMU (jittered clock, 97 Hz) to 50 Hz over [0, 2 s]: each column interpolated linearly,
    the error states unknown (NaN), the grade the filter assumes; samples short of the span refused."""
    rng = np.random.default_rng(2)
    t = np.sort(np.concatenate([[-0.013, 2.02], rng.uniform(0.0, 2.0, 192)]))
    f = np.column_stack([np.sin(3 * t), 0.2 * t, -9.8 + np.cos(t)])
    w = np.column_stack([0.1 * t, -0.05 * t**2, np.full(t.size, 0.02)])
    imu = recorded_imu(t, f, w, 2.0, "tactical", 50.0)
    assert len(imu) == 101 and imu.rate_hz == 50.0 and imu.grade is get_grade("tactical")
    np.testing.assert_allclose(imu.t_s, np.arange(101) / 50.0, rtol=0, atol=1e-12)
    for k in range(3):
        np.testing.assert_array_equal(imu.f_body_mps2[:, k], np.interp(imu.t_s, t, f[:, k]))
        np.testing.assert_array_equal(imu.w_body_rps[:, k], np.interp(imu.t_s, t, w[:, k]))
    for unknown in (imu.accel_bias_mps2, imu.gyro_bias_rps, imu.accel_turn_on_mps2, imu.gyro_turn_on_rps):
        assert unknown.shape[-1] == 3 and np.isnan(unknown).all()
    assert imu.accel_bias_mps2.shape == imu.gyro_bias_rps.shape == (101, 3)
    assert imu.accel_matrix.shape == imu.gyro_matrix.shape == (3, 3)
    assert np.isnan(imu.accel_matrix).all() and np.isnan(imu.gyro_matrix).all()
    for lo, hi in ((0.01, 2.02), (-0.01, 1.99)):
        inside = (t >= lo) & (t <= hi)
        with pytest.raises(ValueError, match=r"the IMU samples cover .* s, not 0\.\.2\.000 s"):
            recorded_imu(t[inside], f[inside], w[inside], 2.0, "tactical", 50.0)
    with pytest.raises(ValueError, match="cover"):  # one sample is no record, even at the one instant asked
        recorded_imu(np.zeros(1), f[:1], w[:1], 0.0, "tactical", 50.0)


def test_turn_on_errors_are_zero_mean_with_the_grade_sigmas_over_seeds() -> None:
    """Over 400 runs (1200 draws per kind): scale factors, misalignments and turn-on biases have mean 0
    and the grade's sigma. Sampling bounds for N = 1200: |mean| < 5 sigma / sqrt(N) = 0.14 sigma and the
    sample sigma within 5 / sqrt(2 N) = 10 %; the six misalignments of one matrix are distinct draws."""
    grade = only(
        GRADES["consumer"],
        accel_scale_factor=0.01, gyro_scale_factor=0.002, accel_misalignment_rad=0.003, gyro_misalignment_rad=0.004,
        accel_turn_on_sigma=0.2, gyro_turn_on_sigma=1e-3,
    )  # fmt: skip
    runs = [simulate_imu(static_trajectory(0.1), grade, 50.0, seed=s) for s in range(400)]
    off = ~np.eye(3, dtype=bool)
    draws = {
        "accel scale factor": (np.array([np.diag(r.accel_matrix) - 1.0 for r in runs]), 0.01),
        "gyro scale factor": (np.array([np.diag(r.gyro_matrix) - 1.0 for r in runs]), 0.002),
        "accel misalignment": (np.array([r.accel_matrix[off] for r in runs]), 0.003),
        "gyro misalignment": (np.array([r.gyro_matrix[off] for r in runs]), 0.004),
        "accel turn-on": (np.array([r.accel_turn_on_mps2 for r in runs]), 0.2),
        "gyro turn-on": (np.array([r.gyro_turn_on_rps for r in runs]), 1e-3),
    }
    for name, (x, sigma) in draws.items():
        n = x.size
        assert abs(x.mean()) < 5.0 * sigma / math.sqrt(n), name
        assert x.std() == pytest.approx(sigma, rel=5.0 / math.sqrt(2.0 * n)), name
    assert all(len(set(r.gyro_matrix[off])) == 6 and len(set(r.accel_matrix[off])) == 6 for r in runs[:5])
    # the turn-on stream is the named one (module doc): its first three draws are the accelerometer's
    expected = generator(7, "imu.turn_on").normal(0.0, 1.0, 3) * 0.2
    np.testing.assert_array_equal(
        simulate_imu(static_trajectory(0.1), grade, 50.0, seed=7).accel_turn_on_mps2, expected
    )


def test_bias_random_walk_starts_at_zero_and_grows_as_the_square_root_of_time() -> None:
    """Random walk K only: b_0 = 0, b_1 != 0, and over 300 runs the sigma at t is K sqrt(t) (each axis
    its own walk), within 5 / sqrt(2 N) for N = 900 draws."""
    k_g, k_a = 1e-4, 2e-3
    grade = only(GRADES["consumer"], gyro_bias_random_walk=k_g, accel_bias_random_walk=k_a)
    runs = [simulate_imu(static_trajectory(4.0), grade, 25.0, seed=s) for s in range(300)]
    for r in runs[:3]:
        assert np.all(r.gyro_bias_rps[0] == 0.0) and np.all(r.gyro_bias_rps[1] != 0.0)
    for attr, k in (("gyro_bias_rps", k_g), ("accel_bias_mps2", k_a)):
        for i, t in ((25, 1.0), (100, 4.0)):
            x = np.array([getattr(r, attr)[i] for r in runs])
            assert x.std() == pytest.approx(k * math.sqrt(t), rel=5.0 / math.sqrt(2.0 * x.size)), (attr, t)


def test_sampling_clock_defaults_and_slow_rates() -> None:
    traj = static_trajectory(4.0)
    late = Trajectory(
        traj.t_s + 5.0, traj.lat_rad, traj.lon_rad, traj.alt_m, traj.v_ned_mps, traj.rpy_rad, traj.f_body_mps2,
        traj.w_body_rps,
    )  # fmt: skip
    imu = simulate_imu(late, "ideal", seed=0)
    assert imu.rate_hz == 200.0 and len(imu) == 801 and imu.t_s[0] == 5.0 and imu.t_s[-1] == pytest.approx(9.0)
    slow = simulate_imu(traj, "ideal", 0.5, seed=0)  # any positive rate
    np.testing.assert_allclose(slow.t_s, [0.0, 2.0, 4.0])


@pytest.mark.parametrize("phi", [0.0, 0.5, math.exp(-0.005 / 300.0), 1.0 - 1e-9])
def test_first_order_recursion_equals_lfilter_bit_for_bit(phi: float) -> None:
    """The numba recursion stands in for scipy.signal.lfilter (which it must equal exactly, or every
    reference table moves)."""
    from scipy.signal import lfilter

    x = np.random.default_rng(7).standard_normal((5000, 3))
    assert np.array_equal(first_order_recursion(x, phi), lfilter([1.0], [1.0, -phi], x, axis=0))
