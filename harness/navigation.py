"""The comparison run: the same flight and the same sensor noise through every navigation configuration.

References: INS only (IMU + barometer), INS + GNSS. Then one INS + GNSS + vision run per compared
pipeline (edge detector x matcher x timing model). The IMU, barometer and GNSS records are drawn
once from their own named generators and shared by every run (common random numbers), so the
differences between rows come from the pipelines alone.

Vision runs are closed-loop: at each frame's capture time the filter's estimate (pose and
horizontal sigma) drives the orthorectification and sizes the search window; an accepted fix
reaches the filter ``latency_s`` after the capture (the pipeline's timing model), and the filter
applies it at the capture time (buffered replay).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from harness.flight.trajectory import Trajectory, TrajectoryPoint
from harness.fusion.ekf import (
    ErrorTerm,
    Estimate,
    FilterConfig,
    Measurement,
    NavSolution,
    StreamingFilter,
    VisionGuard,
    baro_measurements,
    perturbed_init,
)
from harness.geo.frames import EnuFrame
from harness.geo.source import registration_sigma_m
from harness.hw.dpr import DprCore, DprSchedule
from harness.hw.processor import FrameWork, ProcessorModel
from harness.rng import generator
from harness.scenario import Scenario
from harness.sensors.baro import BaroData, simulate_baro
from harness.sensors.camera import CameraFrame, rotation_body_to_ned
from harness.sensors.gnss.receiver import GnssEpoch
from harness.sensors.gnss.setup import receiver_inputs, simulate_gnss
from harness.sensors.imu import ImuData, simulate_imu
from harness.vision.avl import AvlFix, AvlPipeline
from harness.vision.integrity import HPL_99_FACTOR, FixCorroborator, SolutionSeparation

__all__ = [
    "INS_GNSS",
    "INS_ONLY",
    "Sensors",
    "NavRun",
    "simulate_sensors",
    "BusyCore",
    "core_schedule",
    "gnss_measurements",
    "run_reference",
    "run_vision",
    "vision_free_separation",
    "horizontal_errors_m",
    "vision_measurement",
    "FixDecision",
]

_OUTPUT_RATE_HZ = 10.0


@dataclass(frozen=True)
class Sensors:
    """Every sensor record of one flight (shared by all runs)."""

    imu: ImuData
    baro: BaroData
    gnss: list[GnssEpoch]

    def gnss_measurements(self) -> list[Measurement]:
        """Valid GNSS epochs as position and velocity measurements (no latency)."""
        return gnss_measurements(self.gnss)


def _sensor_seed(scenario_seed: int, name: str) -> int:
    """An int seed for a sensor module, drawn from the scenario's named stream ``sensors.<name>``."""
    return int(generator(scenario_seed, f"sensors.{name}").integers(0, 2**63 - 1))


def simulate_sensors(
    scenario: Scenario,
    trajectory: Trajectory,
    enu: EnuFrame,
    progress: Callable[[float, float], None] | None = None,
    *,
    recorded_imu: ImuData | None = None,
) -> Sensors:
    """IMU, barometer and GNSS over the flight, each from its own seed; ``recorded_imu`` (a replayed
    log's own IMU) instead of a simulated one when given."""
    imu_cfg, baro_cfg = scenario.imu, scenario.baro
    imu = recorded_imu or simulate_imu(
        trajectory, imu_cfg.grade, imu_cfg.rate_hz, seed=_sensor_seed(scenario.seed, "imu")
    )
    baro = simulate_baro(
        trajectory,
        baro_cfg.rate_hz,
        baro_cfg.noise_m,
        baro_cfg.bias_sigma_m,
        baro_cfg.bias_tau_s,
        seed=_sensor_seed(scenario.seed, "baro"),
    )
    inputs = receiver_inputs(scenario.gnss, enu.lat0_rad, enu.lon0_rad)
    gnss = simulate_gnss(trajectory, inputs, _sensor_seed(scenario.seed, "gnss"), progress)
    return Sensors(imu, baro, gnss)


def gnss_measurements(epochs: list[GnssEpoch]) -> list[Measurement]:
    """Position and velocity measurements of the valid epochs, with the receiver's own error model.

    Position: the white (tracking) covariance, and one error term per tracked link and
    Gauss-Markov budget term (the filter keeps them as states); velocity: the Doppler fix's
    covariance.
    """
    out = []
    for e in epochs:
        if not e.valid:
            continue
        errors = tuple(
            ErrorTerm(key, tau, gain)
            for key, tau, gain in zip(e.error_keys, e.error_tau_s, e.error_gain_ned_m, strict=True)
        )
        position = np.array([e.lat_rad, e.lon_rad, e.alt_m])
        out.append(Measurement(e.t_s, e.t_s, "gnss", position, e.cov_white_ned_m2, errors=errors))
        out.append(Measurement(e.t_s, e.t_s, "gnss_vel", e.v_ned_mps, e.cov_vel_ned_m2))
    return out


@dataclass(frozen=True)
class FixDecision:
    """What became of one frame's fix: ``stage`` that decided ("frame", "matcher", "separation",
    "corroboration" or "filter"), whether the filter ``used`` it, and the reason ("" for a fix the
    filter applied after its gate, else the reason of the stage that refused it, e.g. "gated (NIS ...)").
    ``pose_used``: the estimated pose the fix was computed with (at its capture time)."""

    index: int
    stage: str
    used: bool
    reason: str
    pose_used: TrajectoryPoint


@dataclass
class NavRun:
    """One navigation configuration over the flight."""

    name: str
    solution: NavSolution
    fixes: list[AvlFix]
    latency_s: float  # the timing model's latency of one visual fix (0 for references)
    timing: str  # "software" / "rtl N9 (cycles x clock)" / "-"
    vision_wall_s: float  # wall time the vision pipeline itself took over the whole flight
    decisions: list[FixDecision] = field(default_factory=list)  # one per fix, in frame order
    grid_gsd_m: float = float("nan")  # pixel size of the matching grid (vision runs)
    dpr: DprSchedule | None = None  # a DPR core's schedule: the region's architecture per frame


def filter_config(scenario: Scenario) -> FilterConfig:
    """The filter settings of a scenario: its IMU grade and its ``[fusion]`` section."""
    fusion = scenario.fusion
    return FilterConfig(
        imu_grade=scenario.imu.grade,
        gate_probability=fusion.gate_probability,
        vision_reacquire_count=fusion.vision_reacquire_count,
        vision_with_gnss=fusion.vision_with_gnss,
    )


def _initial(scenario: Scenario, trajectory: Trajectory, imu: ImuData, config: FilterConfig) -> TrajectoryPoint:
    """The same perturbed initial estimate for every run, at the first IMU epoch."""
    return perturbed_init(trajectory.at(float(imu.t_s[0])), config, generator(scenario.seed, "fusion.init"))


INS_GNSS = "INS + GNSS"  # the reference run a vision pipeline is compared with
INS_ONLY = "INS only"


def run_reference(scenario: Scenario, trajectory: Trajectory, sensors: Sensors, *, use_gnss: bool) -> NavRun:
    """INS + barometer, with or without GNSS."""
    config = filter_config(scenario)
    flt = StreamingFilter(sensors.imu, _initial(scenario, trajectory, sensors.imu, config), config, _OUTPUT_RATE_HZ)
    for m in baro_measurements(sensors.baro):
        flt.add(m)
    if use_gnss:
        for m in sensors.gnss_measurements():
            flt.add(m)
    flt.advance_to(flt.end_s)
    return NavRun(INS_GNSS if use_gnss else INS_ONLY, flt.solution(), [], 0.0, "-", 0.0)


REGISTRATION_TAU_S = 3600.0  # correlation time of the map's registration error: constant over a flight
MATCHER_WHITE_FRACTION = 0.05  # share of a fix's matcher covariance taken as white (a numerical floor)
HOVER_SPEED_MPS = 0.5  # ground speed (m/s) below which the matcher's error correlation time stops growing


def matcher_correlation_s(footprint_m: float, ground_speed_mps: float) -> float:
    """Correlation time (s) of the matcher's errors: two frames see mostly the same ground, so their
    matching errors agree; the overlap falls about linearly to 0 once the aircraft has flown one
    footprint ``footprint_m``, and a Gauss-Markov process with the same correlation integral has
    ``tau = footprint / (2 v)`` (measured lag-0.5 s correlation of normalised fix errors: 0.87 to 0.99).
    A hovering vehicle keeps seeing the same ground: below :data:`HOVER_SPEED_MPS` the speed is taken
    as that, so ``tau`` is at most one footprint's worth of seconds, not unbounded."""
    return footprint_m / (2.0 * max(ground_speed_mps, HOVER_SPEED_MPS))


def vision_measurement(
    fix: AvlFix,
    latency_s: float,
    rays_body: np.ndarray,
    pose_used: TrajectoryPoint,
    registration_sigma_m: float,
    matcher_tau_s: float,
) -> Measurement:
    """An accepted fix as a 2-D position measurement: (lat, lon) rad, covariance (north, east) m^2.

    Neither part of its error is white. The matcher's error (the fix covariance) is shared by
    frames that see the same ground: all but :data:`MATCHER_WHITE_FRACTION` of it enters as two
    error terms of correlation ``matcher_tau_s`` (gains: the Cholesky factor of that share). The
    map's registration error (``registration_sigma_m`` per axis) is the same for every fix over the
    map: two more terms, which GNSS calibrates while it is available. The filter keeps every term as a
    state, so consecutive fixes are not taken as independent. For its attitude and height Jacobian
    the measurement also carries the fix's rays through its template's edge pixels (body axes; the
    camera's grid of rays ``rays_body`` when the fix has none) and the attitude and height of
    ``pose_used``, the estimate the fix was computed with.
    """
    north_east = fix.covariance_m2[::-1, ::-1]
    chol = np.asarray(np.linalg.cholesky((1.0 - MATCHER_WHITE_FRACTION) * north_east), dtype=np.float64)
    errors = [
        ErrorTerm("vision.matcher.a", matcher_tau_s, chol[:, 0]),
        ErrorTerm("vision.matcher.b", matcher_tau_s, chol[:, 1]),
    ]
    if registration_sigma_m > 0.0:
        errors += [
            ErrorTerm("map.registration.north", REGISTRATION_TAU_S, np.array([registration_sigma_m, 0.0])),
            ErrorTerm("map.registration.east", REGISTRATION_TAU_S, np.array([0.0, registration_sigma_m])),
        ]
    return Measurement(
        fix.t_capture_s,
        fix.t_capture_s + latency_s,
        "vision",
        np.array([fix.lat_rad, fix.lon_rad]),
        MATCHER_WHITE_FRACTION * north_east,
        {
            "frame": fix.index,
            "rays_body": fix.rays_body(rays_body),
            "c_nb_used": rotation_body_to_ned(pose_used.rpy_rad),
            "height_used_m": pose_used.alt_m,
        },
        errors=tuple(errors),
    )


class BusyCore:
    """One core that classifies one frame at a time in ``latency_s`` (s), frame by frame: :meth:`start`
    admits a frame, :meth:`finish` says when its fix reaches the filter. ``policy`` "drop": a frame
    captured while the core is busy is dropped; "queue": it waits until the core is free (first come,
    first served); "unlimited": every frame starts at its capture."""

    def __init__(self, latency_s: float, policy: str) -> None:
        if policy not in ("drop", "queue", "unlimited"):
            raise ValueError(f"unknown busy-core policy {policy!r}")
        self.latency_s, self.policy, self.free_s = latency_s, policy, -math.inf

    def start(self, k: int, t_s: float) -> float | None:
        """When frame ``k``, captured at ``t_s`` (s), starts; None when it is dropped."""
        if self.policy == "drop" and t_s < self.free_s:
            return None
        return max(t_s, self.free_s) if self.policy == "queue" else t_s

    def finish(self, k: int, start_s: float, processor_s: float = 0.0) -> float:
        """When frame ``k``'s fix, started at ``start_s``, reaches the filter: the classifier's seconds,
        then ``processor_s`` of the processor's stages (s); the core is busy until then."""
        self.free_s = start_s + self.latency_s + processor_s
        return self.free_s


def core_schedule(capture_s: np.ndarray, latency_s: float, policy: str) -> np.ndarray:
    """When each frame's fix reaches the filter (s), for frames captured at ``capture_s`` (s,
    increasing) on a :class:`BusyCore` that takes ``latency_s`` per frame; NaN for a dropped frame."""
    core = BusyCore(latency_s, policy)
    out = np.full(capture_s.shape, np.nan)
    for k, t in enumerate(capture_s):
        start = core.start(k, float(t))
        if start is not None:
            out[k] = core.finish(k, start)
    return out


def run_vision(
    scenario: Scenario,
    name: str,
    pipeline: AvlPipeline,
    trajectory: Trajectory,
    sensors: Sensors,
    frames: list[CameraFrame],
    latency_s: float,
    timing: str,
    vision_free: NavSolution,
    progress: Callable[[int, int], None] | None = None,
    *,
    dpr: DprCore | None = None,
    processor: ProcessorModel | None = None,
) -> NavRun:
    """INS + GNSS + visual fixes from ``pipeline``, closed loop through the filter's own estimate.

    Fixes are tested first against ``vision_free``, the INS + GNSS solution of the same sensor records
    (:class:`~harness.vision.integrity.SolutionSeparation`), then for consistency with each other
    (:class:`~harness.vision.integrity.FixCorroborator`), then by the filter's own gate.

    The pipeline runs on one core that takes ``latency_s`` per frame (``timing.busy_core``): a frame
    captured while it is busy is dropped ("core busy"), or waits its turn (its fix is that much older
    when it reaches the filter), or, with "unlimited", every frame is processed at once. A DPR core's
    region (:mod:`harness.hw.dpr`) takes its place for ``dpr``. With a ``processor``, each processed
    frame also takes the processor's seconds for its own work (template pixels, DFT points), and the
    run's latency is the mean over the processed frames."""
    config = filter_config(scenario)
    gnss = sensors.gnss_measurements()
    registration = registration_sigma_m(scenario.map, pipeline.tile)
    gnss_s = np.array([m.t_capture_s for m in gnss if m.kind == "gnss"])
    separation = vision_free_separation(vision_free, pipeline.enu, gnss_s, config.gnss_in_use_s)
    flt = StreamingFilter(
        sensors.imu,
        _initial(scenario, trajectory, sensors.imu, config),
        config,
        _OUTPUT_RATE_HZ,
        vision_guard=_estimate_guard(separation, pipeline.enu, registration),
    )
    for m in baro_measurements(sensors.baro):
        flt.add(m)
    for m in gnss:
        flt.add(m)
    fixes = []
    pending: dict[int, FixDecision] = {}  # frame index -> decision before the filter's word
    corroborator = FixCorroborator()
    wall = 0.0
    rays = pipeline.camera.rays_body()
    grid_gsd = pipeline.tile.gsd_m * pipeline.map_edges.decimation
    exclusion_m = pipeline.config.match.exclusion_px * grid_gsd
    every = scenario.output.rerun_every
    capture_s = np.array([f.t_s for f in frames])
    region = dpr.region(capture_s, gnss_s) if dpr is not None else None
    core = region or BusyCore(latency_s, scenario.timing.busy_core)
    busy_s: list[float] = []  # the processed frames' seconds on the core, capture or start to arrival
    for i, frame in enumerate(frames):
        if frame.t_s > flt.end_s:
            break
        flt.advance_to(frame.t_s)
        estimate = flt.estimate()
        corroborator.observe(frame.t_s, estimate.pose.v_ned_mps[0:2])
        predicted_sigma = _predicted_fix_sigma_m(estimate, registration)
        start = core.start(i, frame.t_s)
        if start is None:
            fix = pipeline.skip(frame, f"core busy (until {core.free_s:.2f} s): frame dropped")
        else:
            fix = pipeline.process(frame, estimate.pose, predicted_sigma, keep_arrays=i % every == 0)
            work = FrameWork(fix.template_px, fix.dft_points)
            on_processor = 0.0 if processor is None else processor.frame_seconds(work)
            arrival = core.finish(i, start, on_processor)
            busy_s.append(arrival - start)
            age = arrival - frame.t_s  # capture to the fix reaching the filter, s
        wall += fix.latency_s
        fixes.append(fix)
        if not fix.accepted:
            stage = "frame" if not np.isfinite(fix.peak) else "matcher"
            pending[fix.index] = FixDecision(fix.index, stage, False, fix.reason, estimate.pose)
        else:
            north_east = _fix_north_east(pipeline, fix)
            footprint = math.sqrt(math.prod(pipeline.camera.nadir_footprint_m(estimate.pose.alt_m)))
            tau = matcher_correlation_s(footprint, float(np.hypot(*estimate.pose.v_ned_mps[0:2])))
            # the filter's 99 % gate wider than the matcher's exclusion radius: a wrong peak would pass it
            capture = HPL_99_FACTOR * predicted_sigma > exclusion_m
            # what else moves a fix off the true position: the map's registration, the attitude used
            elsewhere = np.eye(2) * (registration**2 + _attitude_ground_sigma_m(estimate) ** 2)
            stage = "separation"
            passed, why = separation.check(fix.t_capture_s, north_east, fix.covariance_m2[::-1, ::-1], elsewhere)
            if passed:
                stage = "corroboration"
                passed, why = corroborator.check(
                    fix.t_capture_s,
                    north_east,
                    fix.covariance_m2[::-1, ::-1],
                    estimate.pose.v_ned_mps[0:2],
                    estimate.cov[3:5, 3:5],
                    1.0 - MATCHER_WHITE_FRACTION,
                    tau,
                    min_separation_m=0.5 * footprint if capture else 0.0,
                    peak_ratio=fix.peak_ratio,
                    min_peak_ratio=scenario.pipelines.capture_peak_ratio if capture else 1.0,
                )
            if passed:
                flt.add(vision_measurement(fix, age, rays, estimate.pose, registration, tau))
                pending[fix.index] = FixDecision(fix.index, "filter", False, "not applied", estimate.pose)
            else:
                pending[fix.index] = FixDecision(fix.index, stage, False, why, estimate.pose)
        if progress is not None:
            progress(i + 1, len(frames))
    flt.advance_to(flt.end_s)
    solution = flt.solution()
    for record in solution.updates:
        if record.kind == "vision":
            index = int(record.extra["frame"])
            used = record.accepted
            what = _FILTER_REASONS.get(record.reason, record.reason)
            reason = "" if record.reason == "accepted" else f"{what} (NIS {record.nis:.3g})"
            pending[index] = replace(pending[index], stage="filter", used=used, reason=reason)
    decisions = [pending[f.index] for f in fixes]
    schedule = None if region is None else region.schedule()
    latency = latency_s if processor is None or not busy_s else float(np.mean(busy_s))
    return NavRun(name, solution, fixes, latency, timing, wall, decisions, grid_gsd, schedule)


_FILTER_REASONS = {"estimate separated": "update would leave the vision-free bound"}


def _predicted_fix_sigma_m(estimate: Estimate, registration_sigma_m: float) -> float:
    """1-sigma uncertainty (m) of where the next fix should land, which sizes the search window: the
    horizontal position (the larger eigenvalue of its block), the map's registration, and the ground
    motion of a roll/pitch error."""
    ground = _attitude_ground_sigma_m(estimate)
    return math.sqrt(estimate.horizontal_sigma_m**2 + registration_sigma_m**2 + ground**2)


def _attitude_ground_sigma_m(estimate: Estimate) -> float:
    """1-sigma ground motion (m) of the estimated roll/pitch error at the estimated height: the largest
    eigenvalue of the tilt block times the height (the camera looks down)."""
    tilt = float(np.sqrt(max(np.linalg.eigvalsh(estimate.cov[6:8, 6:8])[-1], 0.0)))
    return max(estimate.pose.alt_m, 0.0) * tilt


def vision_free_separation(
    solution: NavSolution, enu: EnuFrame, gnss_s: np.ndarray, gnss_in_use_s: float
) -> SolutionSeparation:
    """``solution`` (INS + GNSS, no vision) as the reference of the fixes' solution separation, in the
    local north/east (m) of ``enu`` on the ellipsoid, as the fixes are; ``gnss_s``: the times (s) of
    the receiver's position fixes, within ``gnss_in_use_s`` after which the test is off."""
    ground = enu.from_geodetic(solution.lat_rad, solution.lon_rad, np.zeros(len(solution)))
    cov = solution.pos_cov[:, 0:2, 0:2].copy()
    return SolutionSeparation(solution.t_s, ground[:, 1::-1].copy(), cov, np.sort(gnss_s), gnss_in_use_s)


def _estimate_guard(separation: SolutionSeparation, enu: EnuFrame, registration_sigma_m: float) -> VisionGuard:
    """The filter's vision guard: an update may not move the estimate outside the vision-free
    solution's bound (:meth:`~harness.vision.integrity.SolutionSeparation.allows_update`), with the
    estimate's own covariance before the update and the map's registration (m, per axis) on top."""
    registration = np.eye(2) * registration_sigma_m**2

    def allows(t_s: float, before: tuple[float, float], after: tuple[float, float], cov_ne_m2: np.ndarray) -> bool:
        before_ne, after_ne = enu.ground_en_m(*before)[::-1], enu.ground_en_m(*after)[::-1]
        return separation.allows_update(t_s, before_ne, after_ne, cov_ne_m2 + registration)

    return allows


def _fix_north_east(pipeline: AvlPipeline, fix: AvlFix) -> np.ndarray:
    """The fix's position as local (north, east) metres in the pipeline's ENU frame."""
    return pipeline.enu.ground_en_m(fix.lat_rad, fix.lon_rad)[::-1]


def horizontal_errors_m(solution: NavSolution, trajectory: Trajectory, enu: EnuFrame) -> np.ndarray:
    """Horizontal distance (m) between the solution and the truth at each output time."""
    truth = [trajectory.at(float(t)) for t in solution.t_s]
    lat = np.array([p.lat_rad for p in truth])
    lon = np.array([p.lon_rad for p in truth])
    a = enu.from_geodetic(solution.lat_rad, solution.lon_rad, np.zeros(len(lat)))
    b = enu.from_geodetic(lat, lon, np.zeros(len(lat)))
    return np.asarray(np.hypot(*(a - b)[:, :2].T))
