"""Strapdown IMU (accelerometer triad + gyro triad) sampled from a truth trajectory.

Error model, per axis and independently (1 sigma values in :data:`GRADES`)::

    f_meas = M_a f_true + b_a + n_a        w_meas = M_g w_true + b_g + n_g
    b = turn_on + gm + rw

* ``n``: white noise, density N (ARW for gyros in rad/s/sqrt(Hz) = rad/sqrt(s), VRW for
  accelerometers in m/s^2/sqrt(Hz)); a sample at rate fs has sigma N sqrt(fs), so the Allan
  deviation at averaging time tau is N / sqrt(tau) whatever the rate;
* ``gm``: first-order Gauss-Markov bias instability, steady-state sigma and correlation time
  tau, discretised exactly: ``gm <- exp(-dt/tau) gm + sigma sqrt(1 - exp(-2 dt/tau)) w``,
  started from its stationary distribution; its statistics do not depend on the sample rate;
* ``rw``: bias random walk, density K (units/s/sqrt(Hz)): ``rw <- rw + K sqrt(dt) w``, from 0;
* ``turn_on``: constant bias drawn once per run;
* ``M = I + diag(scale factor) + misalignment``: scale-factor errors on the diagonal,
  small-angle axis misalignments off the diagonal, drawn once per run.

Sampling: the IMU samples at ``t0 + k / rate_hz`` (k = 0, 1, ...) while inside the truth
record; the truth specific force and inertial body rates (body axes x fwd, y right, z down) are
linearly interpolated to those instants, so each sample is an instantaneous reading (not an
average over the sample interval). Random streams: ``imu.accel`` and ``imu.gyro`` (white noise,
Gauss-Markov and random-walk drives, in that order), ``imu.turn_on`` (turn-on biases, scale
factors, misalignments).

Grade numbers: white noise and bias instability B come from the reference sheet (a datasheet
bias instability maps to the Gauss-Markov sigma B / 0.617); correlation times are the PX4
simulator's (1000 s gyro, 300 s accel) for every grade; turn-on biases are the residuals left
after an autopilot's at-rest start-up calibration; random walks, scale factors and
misalignments are typical calibrated values for the class (our choices, see each profile).
``ideal`` reproduces the truth exactly (for validating a mechanisation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from harness.flight.trajectory import Trajectory
from harness.rng import generator
from harness.sensors.gauss_markov import gauss_markov

__all__ = ["ImuGrade", "ImuData", "GRADES", "get_grade", "recorded_imu", "simulate_imu"]

FloatArray = NDArray[np.float64]

_DEG = math.pi / 180.0
_G0 = 9.80665
_MG = 1e-3 * _G0  # m/s^2 per milli-g
_UG = 1e-6 * _G0
_HOUR = 3600.0
_GM_FROM_INSTABILITY = 1.0 / 0.617  # datasheet bias instability -> Gauss-Markov sigma


@dataclass(frozen=True)
class ImuGrade:
    """Error budget of one IMU class, per axis, 1 sigma, SI units.

    Gyro quantities in rad/s (densities rad/s/sqrt(Hz), random walk rad/s/sqrt(s)),
    accelerometer quantities in m/s^2 (densities m/s^2/sqrt(Hz), random walk m/s^2/sqrt(s));
    scale factors are fractions (1e-3 = 1000 ppm), misalignments radians.
    """

    name: str
    gyro_noise_density: float
    gyro_bias_sigma: float
    gyro_bias_tau_s: float
    gyro_bias_random_walk: float
    gyro_turn_on_sigma: float
    gyro_scale_factor: float
    gyro_misalignment_rad: float
    accel_noise_density: float
    accel_bias_sigma: float
    accel_bias_tau_s: float
    accel_bias_random_walk: float
    accel_turn_on_sigma: float
    accel_scale_factor: float
    accel_misalignment_rad: float


GRADES: dict[str, ImuGrade] = {
    # MPU-6000 class: datasheet noise densities; bias instability 50 deg/h and 1 mg (with temperature
    # effects); large turn-on residuals (0.1 deg/s, 30 mg), 0.5 % scale factors, 0.3 deg misalignment.
    "consumer": ImuGrade(
        name="consumer",
        gyro_noise_density=0.005 * _DEG,
        gyro_bias_sigma=50.0 * _DEG / _HOUR * _GM_FROM_INSTABILITY,
        gyro_bias_tau_s=1000.0,
        gyro_bias_random_walk=10.0 * _DEG / _HOUR / math.sqrt(_HOUR),
        gyro_turn_on_sigma=0.1 * _DEG,
        gyro_scale_factor=5e-3,
        gyro_misalignment_rad=0.3 * _DEG,
        accel_noise_density=400.0 * _UG,
        accel_bias_sigma=1.0 * _MG * _GM_FROM_INSTABILITY,
        accel_bias_tau_s=300.0,
        accel_bias_random_walk=0.1 * _MG / math.sqrt(_HOUR),
        accel_turn_on_sigma=30.0 * _MG,
        accel_scale_factor=5e-3,
        accel_misalignment_rad=0.3 * _DEG,
    ),
    # ADIS16448 class with the PX4 simulator's noise densities (2 x 35 deg/h/sqrt(Hz), i.e. ARW
    # 1.17 deg/sqrt(h); 2 x 2 mm/s^2/sqrt(Hz), VRW 0.24 m/s/sqrt(h)) and correlation times;
    # datasheet bias instability 14.5 deg/h and 0.25 mg; turn-on residuals 0.02 deg/s and 5 mg.
    "industrial": ImuGrade(
        name="industrial",
        gyro_noise_density=2.0 * 35.0 * _DEG / _HOUR,
        gyro_bias_sigma=14.5 * _DEG / _HOUR * _GM_FROM_INSTABILITY,
        gyro_bias_tau_s=1000.0,
        gyro_bias_random_walk=2.0 * _DEG / _HOUR / math.sqrt(_HOUR),
        gyro_turn_on_sigma=0.02 * _DEG,
        gyro_scale_factor=1e-3,
        gyro_misalignment_rad=0.05 * _DEG,
        accel_noise_density=2.0 * 2.0e-3,
        accel_bias_sigma=0.25 * _MG * _GM_FROM_INSTABILITY,
        accel_bias_tau_s=300.0,
        accel_bias_random_walk=0.02 * _MG / math.sqrt(_HOUR),
        accel_turn_on_sigma=5.0 * _MG,
        accel_scale_factor=1e-3,
        accel_misalignment_rad=0.05 * _DEG,
    ),
    # ADIS16488 class: ARW 0.3 deg/sqrt(h), bias instability 6.5 deg/h, VRW 0.029 m/s/sqrt(h), 0.1 mg;
    # turn-on residuals 0.005 deg/s and 1 mg.
    "tactical": ImuGrade(
        name="tactical",
        gyro_noise_density=0.3 * _DEG / 60.0,
        gyro_bias_sigma=6.5 * _DEG / _HOUR * _GM_FROM_INSTABILITY,
        gyro_bias_tau_s=1000.0,
        gyro_bias_random_walk=0.5 * _DEG / _HOUR / math.sqrt(_HOUR),
        gyro_turn_on_sigma=0.005 * _DEG,
        gyro_scale_factor=3e-4,
        gyro_misalignment_rad=0.02 * _DEG,
        accel_noise_density=0.029 / 60.0,
        accel_bias_sigma=0.1 * _MG * _GM_FROM_INSTABILITY,
        accel_bias_tau_s=300.0,
        accel_bias_random_walk=0.01 * _MG / math.sqrt(_HOUR),
        accel_turn_on_sigma=1.0 * _MG,
        accel_scale_factor=3e-4,
        accel_misalignment_rad=0.02 * _DEG,
    ),
    "ideal": ImuGrade("ideal", 0.0, 0.0, 1000.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 300.0, 0.0, 0.0, 0.0, 0.0),
}


def get_grade(grade: str | ImuGrade) -> ImuGrade:
    """The profile registered under ``grade`` (or ``grade`` itself); ValueError naming the known ones."""
    if isinstance(grade, ImuGrade):
        return grade
    try:
        return GRADES[grade]
    except KeyError:
        raise ValueError(f"unknown IMU grade {grade!r}; known grades: {', '.join(GRADES)}") from None


@dataclass(frozen=True)
class ImuData:
    """IMU samples and the true error states behind them (body axes, SI units).

    ``f_body_mps2`` / ``w_body_rps``: measured specific force and inertial body rate, (M, 3);
    ``accel_bias_mps2`` / ``gyro_bias_rps``: the true additive bias (turn-on + Gauss-Markov +
    random walk) at each sample, (M, 3); ``*_turn_on``: its constant part, (3,);
    ``*_matrix``: the scale-factor/misalignment matrix M, (3, 3). The true error states of a
    recorded IMU (:func:`recorded_imu`) are unknown: NaN.
    """

    t_s: FloatArray
    f_body_mps2: FloatArray
    w_body_rps: FloatArray
    accel_bias_mps2: FloatArray
    gyro_bias_rps: FloatArray
    accel_turn_on_mps2: FloatArray
    gyro_turn_on_rps: FloatArray
    accel_matrix: FloatArray
    gyro_matrix: FloatArray
    grade: ImuGrade
    rate_hz: float

    def __len__(self) -> int:
        """Number of samples."""
        return int(self.t_s.shape[0])


def _error_matrix(rng: np.random.Generator, scale_factor: float, misalignment_rad: float) -> FloatArray:
    """I + diag(scale factors) + off-diagonal misalignments, each N(0, sigma^2)."""
    m = np.eye(3) + np.diag(rng.normal(0.0, 1.0, 3) * scale_factor)
    off = ~np.eye(3, dtype=bool)
    m[off] += rng.normal(0.0, 1.0, 6) * misalignment_rad
    return m


def _bias_and_noise(
    rng: np.random.Generator, n: int, dt_s: float, density: float, sigma: float, tau_s: float, random_walk: float
) -> tuple[FloatArray, FloatArray]:
    """White noise (n, 3) and the Gauss-Markov + random-walk bias (n, 3) of one triad."""
    noise = rng.standard_normal((n, 3)) * (density / math.sqrt(dt_s))
    gm = gauss_markov(rng, n, 3, sigma, tau_s, dt_s)
    steps = rng.standard_normal((n, 3)) * (random_walk * math.sqrt(dt_s))
    steps[0] = 0.0
    return noise, gm + np.cumsum(steps, axis=0)


def _interp_columns(t: FloatArray, tp: FloatArray, values: FloatArray) -> FloatArray:
    """Linear interpolation of each column of ``values`` (sampled at ``tp``) at ``t``."""
    return np.column_stack([np.interp(t, tp, values[:, i]) for i in range(values.shape[1])])


def _sample_times(duration_s: float, rate_hz: float, t0_s: float = 0.0) -> FloatArray:
    """``t0 + k / rate_hz`` for k = 0, 1, ... while inside ``duration_s`` (s)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate_hz must be a positive number of Hz, got {rate_hz!r}")
    n = int(math.floor(duration_s * rate_hz + 1e-9)) + 1
    return np.asarray(t0_s + np.arange(n) * (1.0 / rate_hz), dtype=np.float64)


def recorded_imu(
    t_s: FloatArray, f_body_mps2: FloatArray, w_body_rps: FloatArray, duration_s: float, grade: str | ImuGrade,
    rate_hz: float,
) -> ImuData:  # fmt: skip
    """A recorded IMU's samples (times ``t_s`` in s on the trajectory's clock, specific force and
    inertial body rate (M, 3), body axes x fwd, y right, z down) as :class:`ImuData` at ``rate_hz``
    over ``[0, duration_s]``: each column linearly interpolated to the sample instants, as
    :func:`simulate_imu` samples the truth (at the recording's own rate nothing is interpolated
    but the clock jitter). ``grade`` is what the filter assumes of it; its true errors are unknown
    (NaN). The samples must cover the whole span."""
    t = _sample_times(duration_s, rate_hz)
    if t_s.size < 2 or t_s[0] > t[0] or t_s[-1] < t[-1]:
        raise ValueError(f"the IMU samples cover {t_s[0]:.3f}..{t_s[-1]:.3f} s, not 0..{duration_s:.3f} s")
    unknown = np.full((t.size, 3), np.nan)
    return ImuData(
        t_s=t,
        f_body_mps2=_interp_columns(t, t_s, f_body_mps2),
        w_body_rps=_interp_columns(t, t_s, w_body_rps),
        accel_bias_mps2=unknown,
        gyro_bias_rps=unknown.copy(),
        accel_turn_on_mps2=np.full(3, np.nan),
        gyro_turn_on_rps=np.full(3, np.nan),
        accel_matrix=np.full((3, 3), np.nan),
        gyro_matrix=np.full((3, 3), np.nan),
        grade=get_grade(grade),
        rate_hz=float(rate_hz),
    )


def simulate_imu(trajectory: Trajectory, grade: str | ImuGrade, rate_hz: float = 200.0, *, seed: int) -> ImuData:
    """Measured IMU samples at ``rate_hz`` over the trajectory, for profile ``grade`` (see module doc)."""
    g = get_grade(grade)
    t = _sample_times(trajectory.duration_s, rate_hz, float(trajectory.t_s[0]))
    n, dt = t.size, 1.0 / rate_hz
    f_true = _interp_columns(t, trajectory.t_s, trajectory.f_body_mps2)
    w_true = _interp_columns(t, trajectory.t_s, trajectory.w_body_rps)

    rng_on = generator(seed, "imu.turn_on")
    accel_on = rng_on.normal(0.0, 1.0, 3) * g.accel_turn_on_sigma
    gyro_on = rng_on.normal(0.0, 1.0, 3) * g.gyro_turn_on_sigma
    m_a = _error_matrix(rng_on, g.accel_scale_factor, g.accel_misalignment_rad)
    m_g = _error_matrix(rng_on, g.gyro_scale_factor, g.gyro_misalignment_rad)

    n_a, b_a = _bias_and_noise(
        generator(seed, "imu.accel"), n, dt, g.accel_noise_density, g.accel_bias_sigma, g.accel_bias_tau_s,
        g.accel_bias_random_walk,
    )  # fmt: skip
    n_g, b_g = _bias_and_noise(
        generator(seed, "imu.gyro"), n, dt, g.gyro_noise_density, g.gyro_bias_sigma, g.gyro_bias_tau_s,
        g.gyro_bias_random_walk,
    )  # fmt: skip
    b_a += accel_on
    b_g += gyro_on
    return ImuData(
        t_s=t,
        f_body_mps2=f_true @ m_a.T + b_a + n_a,
        w_body_rps=w_true @ m_g.T + b_g + n_g,
        accel_bias_mps2=b_a,
        gyro_bias_rps=b_g,
        accel_turn_on_mps2=accel_on,
        gyro_turn_on_rps=gyro_on,
        accel_matrix=m_a,
        gyro_matrix=m_g,
        grade=g,
        rate_hz=float(rate_hz),
    )
