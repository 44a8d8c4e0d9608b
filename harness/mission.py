"""One mission end to end: scenario -> tiles -> JSBSim flight (or a replayed log) -> sensors -> every navigation run.

``run_mission`` does the work and returns plain results; :mod:`harness.io.run_folder` writes
them (atomically) and :mod:`harness.eval.report` tabulates them. The CLI only wires these up.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from harness.errors import HarnessError, ScenarioError
from harness.flight.jsbsim_flight import FlightResult, Waypoint, fly_script, fly_waypoints
from harness.flight.log_replay import FlightLogError, log_imu_samples, log_trajectory, read_flight_log
from harness.flight.trajectory import TrajectoryPoint
from harness.forked import Report, Task, run_tasks
from harness.geo.frames import EnuFrame
from harness.geo.source import TilePair, open_tiles, registration_sigma_m
from harness.geo.tile import MapTile
from harness.hw.dpr import DprCore, partial_bitstream_bytes
from harness.hw.processor import ProcessorModel, load_processor, nominal_work
from harness.hw.synth import SynthError, estimated_clock_ns
from harness.hw.timing import ARCHITECTURES, Architecture
from harness.navigation import (
    INS_GNSS,
    INS_ONLY,
    NavRun,
    Sensors,
    run_reference,
    run_vision,
    simulate_sensors,
)
from harness.rng import generator
from harness.scenario import Scenario
from harness.sensors.camera import SCENE_RUNS_PER_WORKER, CameraFrame, CameraModel, CameraRenderer, SceneProgress
from harness.sensors.imu import ImuData, recorded_imu
from harness.vision.avl import AvlConfig, AvlPipeline, MatchingGrid
from harness.vision.edges import EdgeDetector, make_detector
from harness.vision.edges.rtl import DPR_DETECTOR, RTL_PREFIX, architecture_of, is_literal, streamed_detector
from harness.vision.matching import MatchConfig, Matcher
from harness.vision.svr import SvrModel, load_model

__all__ = [
    "MissionResult",
    "PipelineSpec",
    "Progress",
    "StageClock",
    "Flown",
    "Sortie",
    "fly",
    "fly_and_render",
    "run_mission",
    "matching_grid",
]

T = TypeVar("T")

# (stage label, units done, units in total); the CLI draws it as a progress bar.
Progress = Callable[[str, float, float], None]


def stage_progress(progress: Progress | None, stage: str) -> Callable[[float, float], None] | None:
    """A (done, total) callback reporting under ``stage``, or None without a progress sink."""
    if progress is None:
        return None
    sink = progress
    return lambda done, total: sink(stage, done, total)


_TILE_MARGIN_PX = 8.0  # the flight must stay this far inside the tile edge
MIN_REPLAY_HEIGHT_M = 2.0  # a replayed flight must stay this high above home (below, the camera sees a few pixels)


@dataclass
class StageClock:
    """Wall time per named stage, in seconds, in the order the stages ran."""

    seconds: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the enclosed block as stage ``name``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start


@dataclass(frozen=True)
class PipelineSpec:
    """A compared pipeline: edge detector x matcher x timing model."""

    name: str
    detector: EdgeDetector
    matcher: Matcher
    latency_s: float  # the classifier's seconds per frame (a DPR core: its slowest candidate's)
    timing: str
    dpr: DprCore | None = None  # the rtl-dpr pipeline's reconfigurable core
    processor: ProcessorModel | None = None  # the processor of the stages around the classifier (rtl-*)


@dataclass
class MissionResult:
    """What one mission produced: truth, frames, sensors, every navigation run, stage times."""

    scenario: Scenario
    flight: FlightResult
    frames: list[CameraFrame]
    sensors: Sensors
    runs: list[NavRun]  # INS only, INS + GNSS, then one per compared pipeline
    enu: EnuFrame
    clock: StageClock
    map_path: Path
    map_crs: str | None
    registration_sigma_m: float = 0.0  # the map's registration error the filter assumed (1 sigma, m)
    svr_model_hash: str = ""  # the SVR model the svr-* and rtl-* detectors used
    camera_rays_body: np.ndarray = field(default_factory=lambda: np.array([[0.0, 0.0, 1.0]]))  # (K, 3) unit, body

    @property
    def vision_runs(self) -> list[NavRun]:
        """The runs that used visual fixes."""
        return [r for r in self.runs if r.fixes]


def _fly(scenario: Scenario, tiles: TilePair, progress: Progress | None) -> tuple[FlightResult, ImuData | None]:
    """The truth flight, and the IMU recorded with it (a replayed log with imu.source = 'log'), else None."""
    cfg = scenario.flight
    lat_min, lat_max, lon_min, lon_max = tiles.reference.inner_latlon_box(_TILE_MARGIN_PX)
    if tiles.imagery is not tiles.reference:
        b = tiles.imagery.inner_latlon_box(_TILE_MARGIN_PX)
        lat_min, lat_max, lon_min, lon_max = (
            max(lat_min, b[0]),
            min(lat_max, b[1]),
            max(lon_min, b[2]),
            min(lon_max, b[3]),
        )

    def inside(lat: float, lon: float) -> bool:
        return lat_min <= lat <= lat_max and lon_min <= lon <= lon_max

    report = stage_progress(progress, "flight")
    if cfg.source == "log":
        return _replay(scenario, inside, (lat_min, lat_max, lon_min, lon_max))
    aircraft_dir = scenario.resolve(cfg.aircraft_dir) if cfg.aircraft_dir else None
    if cfg.script is not None:
        scripted = fly_script(
            scenario.resolve(cfg.script),
            aircraft_dir=aircraft_dir,
            truth_rate_hz=cfg.truth_rate_hz,
            inside_tile=inside,
            progress=report,
        )
        return scripted, None
    assert cfg.waypoints_deg is not None
    for i, (lat, lon, _) in enumerate(cfg.waypoints_deg):
        if not inside(math.radians(lat), math.radians(lon)):
            deg = [math.degrees(v) for v in (lat_min, lat_max, lon_min, lon_max)]
            also = " and the camera imagery" if tiles.imagery is not tiles.reference else ""
            raise ScenarioError(
                f"{scenario.source_path or scenario.name}: flight.waypoints_deg[{i}] = ({lat:.5f}, {lon:.5f}) is "
                f"outside the imagery: waypoints must lie in lat {deg[0]:.5f}..{deg[1]:.5f}, "
                f"lon {deg[2]:.5f}..{deg[3]:.5f} deg (the map tile{also}, less {_TILE_MARGIN_PX:g} px at the edges)"
            )
    waypoints = [Waypoint(np.radians(lat), np.radians(lon), alt) for lat, lon, alt in cfg.waypoints_deg]
    flown = fly_waypoints(
        waypoints,
        cfg.speed_mps,
        aircraft=cfg.aircraft,
        aircraft_dir=aircraft_dir,
        truth_rate_hz=cfg.truth_rate_hz,
        max_duration_s=cfg.max_duration_s,
        inside_tile=inside,
        progress=report,
    )
    return flown, None


def _replay(
    scenario: Scenario, inside: Callable[[float, float], bool], box: tuple[float, float, float, float]
) -> tuple[FlightResult, ImuData | None]:
    """The truth of a replayed flight log, and its recorded IMU when imu.source = 'log'; FlightLogError
    when it leaves the imagery or flies too low, or the IMU asked for is not in the log."""
    cfg = scenario.flight
    assert cfg.log is not None
    wall0 = time.perf_counter()
    path = scenario.resolve(cfg.log)
    log = read_flight_log(path, sysid=cfg.log_sysid)
    traj = log_trajectory(log, cfg.truth_rate_hz, start_s=cfg.start_s, end_s=cfg.end_s, max_gap_s=cfg.max_gap_s)
    outside = np.flatnonzero([not inside(p, q) for p, q in zip(traj.lat_rad, traj.lon_rad, strict=True)])
    if outside.size:
        k, last = int(outside[0]), int(outside[-1])
        deg = [math.degrees(v) for v in box]
        raise FlightLogError(
            f"{path}: the flight leaves the imagery at t = {traj.t_s[k]:.2f} s of the window (lat "
            f"{math.degrees(traj.lat_rad[k]):.6f}, lon {math.degrees(traj.lon_rad[k]):.6f} deg) and is outside it "
            f"until {traj.t_s[last]:.2f} s ({outside.size / traj.rate_hz():.1f} s in all); the imagery covers lat "
            f"{deg[0]:.5f}..{deg[1]:.5f}, lon {deg[2]:.5f}..{deg[3]:.5f} deg; the log is centred on lat "
            f"{math.degrees(float(np.mean(log.lat_rad))):.5f}, lon {math.degrees(float(np.mean(log.lon_rad))):.5f}: "
            "move map.center_deg there, enlarge the map, or choose a window (flight.start_s, flight.end_s)"
        )
    low = np.flatnonzero(traj.alt_m < MIN_REPLAY_HEIGHT_M)
    if low.size:
        k = int(low[0])
        raise FlightLogError(
            f"{path}: the flight is {traj.alt_m[k]:.1f} m above home at t = {traj.t_s[k]:.2f} s of the window, "
            f"below the {MIN_REPLAY_HEIGHT_M:g} m a replay needs (the camera footprint); choose a window while "
            "airborne (flight.start_s, flight.end_s)"
        )
    imu = None
    if scenario.imu.source == "log":
        t, f, w = log_imu_samples(log, start_s=cfg.start_s, end_s=cfg.end_s, max_gap_s=cfg.max_gap_s)
        imu = recorded_imu(t, f, w, traj.duration_s, scenario.imu.grade, scenario.imu.rate_hz)
    flight = FlightResult(
        trajectory=traj, legs=(), wall_time_s=time.perf_counter() - wall0, aircraft=f"log {path.name}"
    )
    return flight, imu


@dataclass
class Flown:
    """One flight over its open tiles, before the camera. The tiles may still be decoding (``decoding``,
    on a thread): :meth:`decoded` waits for them."""

    tiles: TilePair
    enu: EnuFrame
    flight: FlightResult
    recorded_imu: ImuData | None = None  # the IMU recorded with a replayed log (imu.source = 'log')
    decoding: Future[None] | None = None

    def decoded(self) -> TilePair:
        """The tiles, decoded (a corrupt file raises its MapError here)."""
        if self.decoding is not None:
            self.decoding.result()
        return self.tiles

    def renderer(self, scenario: Scenario) -> CameraRenderer:
        """The scenario's camera over the decoded tiles, with its noise stream."""
        tiles = self.decoded()
        return CameraRenderer(
            scenario.camera, tiles.imagery, tiles.reference, self.enu, generator(scenario.seed, "camera.noise")
        )


@dataclass
class Sortie:
    """One flight and its camera frames, with the open tiles they came from."""

    tiles: TilePair
    enu: EnuFrame
    flight: FlightResult
    camera: CameraModel
    frames: list[CameraFrame]
    recorded_imu: ImuData | None = None  # the IMU recorded with a replayed log (imu.source = 'log')


@contextmanager
def fly(scenario: Scenario, clock: StageClock, progress: Progress | None = None, workers: int = 1) -> Iterator[Flown]:
    """Open and decode the tiles and fly the scenario; close the tiles after. With ``workers`` > 1 the
    tiles decode on a thread meanwhile, and go on while the caller simulates its sensors, until
    :meth:`Flown.decoded` (GDAL releases the GIL while it decodes; the flight reads no pixel)."""
    with clock.stage("tiles"):
        tiles = open_tiles(scenario.map, scenario.seed, scenario.base_dir)

    def decode() -> None:
        with clock.stage("decode"):
            tiles.reference.load()  # decoded once, shared by the camera and the matching grid;
            tiles.imagery.load()  # a corrupt file fails here, before the camera

    pool = ThreadPoolExecutor(1, thread_name_prefix="decode") if workers > 1 else None
    try:
        enu = EnuFrame(*tiles.reference.center_latlon, 0.0)
        decoding = pool.submit(decode) if pool is not None else None
        if decoding is None:
            decode()
        with clock.stage("flight"):
            flight, imu = _fly(scenario, tiles, progress)
        yield Flown(tiles, enu, flight, imu, decoding)
    finally:
        if pool is not None:
            pool.shutdown(wait=True)  # a decode still running ends before its tiles close
        tiles.close()


@contextmanager
def fly_and_render(scenario: Scenario, clock: StageClock, progress: Progress | None = None) -> Iterator[Sortie]:
    """Open the tiles, fly the scenario and render its frames at the true pose; close the tiles after."""
    with fly(scenario, clock, progress) as flown:
        with clock.stage("camera"):
            renderer = flown.renderer(scenario)
            frames = renderer.render_trajectory(flown.flight.trajectory, stage_progress(progress, "camera"))
        yield Sortie(flown.tiles, flown.enu, flown.flight, renderer.model, frames, flown.recorded_imu)


def run_mission(scenario: Scenario, progress: Progress | None = None, workers: int = 1) -> MissionResult:
    """Fly once, render the frames and the sensors once, then run every navigation configuration.

    The navigation runs are independent once the frames and sensor records exist: with ``workers`` > 1
    they run on that many forked processes (:mod:`harness.forked`), with the same results. OpenCV and
    the BLAS run on one thread meanwhile (:func:`single_threaded_numerics`), so the results do not
    depend on the machine's core count."""
    with single_threaded_numerics():
        return _run_mission(scenario, progress, workers)


@contextmanager
def single_threaded_numerics() -> Iterator[None]:
    """OpenCV's thread pool and the BLAS's (numpy's OpenBLAS, through threadpoolctl) set to one thread
    inside the block, restored after it. Neither is thread-count invariant, and a closed loop can
    amplify a last-bit difference: the default scenario's Canny RMS error was 1.0363795 m with 2
    OpenCV threads and 1.0363792 m with 1 (session 8); cross-date-idaho seed 5's Sobel outage RMS
    was 7.50 m with OpenBLAS on 2 threads (``harness run`` on 2 cores) and 5.90 m on 1 (a Dask
    worker, whose nanny sets one BLAS thread), a fix accepted in one and not in the other
    (session 13). Forked navigation workers inherit both settings."""
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            yield
    finally:
        cv2.setNumThreads(before)


def _run_mission(scenario: Scenario, progress: Progress | None, workers: int) -> MissionResult:
    clock = StageClock()
    pipelines = _pipelines(scenario, CameraModel.from_config(scenario.camera))  # bad names fail before the flight
    with fly(scenario, clock, progress, workers) as flown:
        traj = flown.flight.trajectory
        with clock.stage("sensors"):
            sensors = simulate_sensors(
                scenario, traj, flown.enu, stage_progress(progress, "GNSS"), recorded_imu=flown.recorded_imu
            )
        # the camera's scenes, both reference runs and the matching grid are independent: on the workers
        # together, longest first (the frames are developed here after, in order: the noise stream and
        # the auto exposure are sequential)
        renderer = flown.renderer(scenario)
        poses = renderer.poses(traj)
        scenes = [_timed("camera", task) for task in renderer.scene_tasks(poses, SCENE_RUNS_PER_WORKER * workers)]

        def reference(use_gnss: bool) -> Task[tuple[NavRun, dict[str, float]]]:
            return _timed(
                f"fusion {INS_GNSS if use_gnss else INS_ONLY}",
                lambda _: run_reference(scenario, traj, sensors, use_gnss=use_gnss),
            )

        grid_task = _timed("matching grid", lambda _: _matching_grid(flown.tiles.reference, renderer.model, poses))
        sink = SceneProgress(stage_progress(progress, "camera"), len(poses), progress)
        first: list[tuple[Any, dict[str, float]]] = run_tasks(
            [reference(True), reference(False), grid_task, *scenes], workers, sink
        )
        with_gnss: NavRun = first[0][0]  # every vision run tests its fixes against it (solution separation)
        ins_only: NavRun = first[1][0]
        grid: MatchingGrid = first[2][0]
        pipelines = _with_processor(scenario, pipelines, flown.tiles.reference, grid, renderer.model, poses)
        with clock.stage("camera"):
            frames = renderer.develop_all(run for run, _ in first[3:])
        sortie = Sortie(flown.tiles, flown.enu, flown.flight, renderer.model, frames, flown.recorded_imu)

        def vision(spec: PipelineSpec) -> Task[tuple[NavRun, dict[str, float]]]:
            def task(report: Report | None) -> tuple[NavRun, dict[str, float]]:
                own = StageClock()
                with own.stage(f"map edges {spec.detector.name}"):
                    edges = grid.segment(spec.detector)
                avl = AvlPipeline(
                    spec.detector,
                    edges,
                    sortie.tiles.reference,
                    sortie.enu,
                    sortie.camera,
                    # the filter models the attitude error, and the map's registration error as a state
                    AvlConfig(MatchConfig(spec.matcher), tilt_sigma_rad=0.0, map_sigma_m=0.0),
                )
                with own.stage(f"vision + fusion {spec.name}"):
                    run = run_vision(
                        scenario,
                        spec.name,
                        avl,
                        traj,
                        sensors,
                        sortie.frames,
                        spec.latency_s,
                        spec.timing,
                        with_gnss.solution,
                        stage_progress(report, f"vision {spec.name}"),
                        dpr=spec.dpr,
                        processor=spec.processor,
                    )
                return run, own.seconds

            return task

        second = run_tasks([vision(spec) for spec in pipelines], workers, progress)
        runs = [ins_only, with_gnss, *(run for run, _ in second)]
        for _, seconds in (*first, *second):
            for stage, s in seconds.items():
                clock.seconds[stage] = clock.seconds.get(stage, 0.0) + s
    return MissionResult(
        scenario,
        sortie.flight,
        sortie.frames,
        sensors,
        runs,
        sortie.enu,
        clock,
        sortie.tiles.reference.path,
        scenario.map.crs,
        registration_sigma_m(scenario.map, sortie.tiles.reference),
        scenario_model(scenario).model_hash(),
        sortie.camera.rays_body(),
    )


def _timed(stage: str, task: Task[T]) -> Task[tuple[T, dict[str, float]]]:
    """``task`` returning its result with its wall time as ``{stage: seconds}``."""

    def run(report: Report | None) -> tuple[T, dict[str, float]]:
        own = StageClock()
        with own.stage(stage):
            result = task(report)
        return result, own.seconds

    return run


def matching_grid(sortie: Sortie) -> MatchingGrid:
    """The reference map on the matching grid for the sortie's camera at its frames' median height."""
    return _matching_grid(sortie.tiles.reference, sortie.camera, [f.pose for f in sortie.frames])


def _matching_grid(reference: MapTile, camera: CameraModel, poses: Sequence[TrajectoryPoint]) -> MatchingGrid:
    """The reference map on the matching grid for ``camera`` at the median height of the frames' ``poses``."""
    return MatchingGrid.for_camera(reference, camera, float(np.median([p.alt_m for p in poses])))


ROM_CLOCK_NS = 10.0  # the paper gives no clock for the truth-table design: 100 MHz, easily met by a 512x1 ROM


def scenario_model(scenario: Scenario) -> SvrModel:
    """The SVR model the scenario's svr-* and rtl-* detectors use: ``pipelines.svr_model``, else the shipped one."""
    path = scenario.pipelines.svr_model
    return load_model(scenario.resolve(path)) if path is not None else load_model()


def measured_cycles_per_window(arch: str, model: SvrModel, literal: bool = False) -> int:
    """Clock cycles per window of architecture ``arch`` (``literal``: its paper-literal datapath) with
    ``model``, as the GHDL cosimulation of its core on the 512 windows back to back measured them (cached
    with the core's decisions)."""
    from harness.hw.cosim import characterise  # cocotb's runner: loaded only for the rtl-* pipelines

    return characterise(arch, model, literal=literal).cycles_per_window


def _clock_ns(scenario: Scenario, arch: Architecture, dpr: bool, literal: bool) -> tuple[float, str]:
    """The clock period an architecture flies at (ns; ``timing.clock_ns``, else ``timing.clock``:
    the paper's, with or without DPR, or our estimate for its binary core or, ``literal``, its
    paper-literal datapath), and a note saying which when it is ours."""
    timing = scenario.timing
    clock = timing.clock_ns.get(arch.id)
    if clock is not None:
        return clock, ""
    if timing.clock == "estimate":
        try:
            clock = estimated_clock_ns(arch.id, timing.routing_factor, literal=literal)
        except SynthError as exc:
            raise ScenarioError(f"{scenario.source_path}: timing.clock = 'estimate': {exc}") from None
        return clock, f" (estimate: cells-only path x {timing.routing_factor:g})"
    return (ROM_CLOCK_NS if arch.paper_clock_ns is None else arch.clock_ns(dpr)), ""


def measured_frame_cycles(arch: str, model: SvrModel, camera: CameraModel, literal: bool = False) -> tuple[int, str]:
    """Clock cycles of one camera frame on architecture ``arch``'s core, and how they were found: a binary
    core's frame through the streaming wrapper edge_stream, simulated (:mod:`harness.hw.frame_timing`); a
    paper-literal core (it has no wrapper of its own): the wrapper's ``W x H`` window tokens x its cycles
    per window (GHDL cosimulation) + the wrapper's fill, measured with the binary core of ``arch``."""
    from harness.hw.frame_timing import frame_timing  # GHDL synth and Verilator: only for the rtl-* pipelines

    frame = frame_timing(arch, camera.width_px, camera.height_px, model)
    size = f"{frame.width} x {frame.height}"
    if not literal:
        return frame.cycles, f"{frame.cycles} cycles per frame (edge_stream {size}, measured)"
    per_window = measured_cycles_per_window(arch, model, literal=True)
    fill = frame.fill_cycles(measured_cycles_per_window(arch, model))
    return frame.tokens * per_window + fill, f"{frame.tokens} tokens ({size}) x {per_window} + {fill} cycles"


def _latency(scenario: Scenario, detector: str, camera: CameraModel) -> tuple[float, str]:
    """Seconds from a frame's capture to its fix reaching the filter, and how that was derived."""
    arch = architecture_of(detector)
    timing = scenario.timing
    if arch is None:
        return timing.software_latency_s, "software (fixed)"
    literal = is_literal(detector)
    clock, source = _clock_ns(scenario, arch, timing.dpr, literal)
    dpr = timing.dpr and arch.paper_dpr_run_time_us is not None
    cycles, cycles_how = measured_frame_cycles(arch.id, scenario_model(scenario), camera, literal)
    seconds = arch.frame_latency_s(cycles, clock_ns=clock, dpr=dpr)
    core = f"{arch.id} literal" if literal else arch.id
    how = f"RTL {core}: {cycles_how} x {clock:g} ns{source}"
    return seconds, how + (" + DPR" if dpr else "")


def _dpr_core(scenario: Scenario, camera: CameraModel) -> tuple[DprCore, str]:
    """The ``rtl-dpr`` core of the scenario's ``[dpr]`` section (paper-literal datapaths), and its timing
    model in words."""
    cfg = scenario.dpr
    model = scenario_model(scenario)
    latency: dict[str, float] = {}
    power: dict[str, float] = {}
    load: dict[str, float] = {}
    energy: dict[str, float] = {}
    words = []
    for name in cfg.candidates:
        arch = ARCHITECTURES[name]
        clock, source = _clock_ns(scenario, arch, dpr=True, literal=True)
        cycles, cycles_how = measured_frame_cycles(name, model, camera, literal=True)
        latency[name] = arch.frame_latency_s(cycles, clock_ns=clock)
        power[name] = float(arch.paper_power_dpr_mw or 0.0) * 1e-3
        # the paper's energy per cycle with DPR (its power x its period), whatever clock the core flies at
        energy[name] = power[name] * arch.frame_latency_s(cycles, clock_ns=arch.clock_ns(dpr=True))
        load[name] = partial_bitstream_bytes(name, cfg.bitstream) / cfg.configuration_bytes_per_s
        words.append(f"{name} {cycles_how} x {clock:g} ns{source}")
    if cfg.budget == "energy":
        budgets = (cfg.energy_budget_mj * 1e-3, cfg.energy_budget_denied_mj * 1e-3)
        limit = f"energy budget {cfg.energy_budget_mj:g} mJ, {cfg.energy_budget_denied_mj:g} mJ without GNSS"
    else:
        budgets = (cfg.latency_budget_s, cfg.latency_budget_denied_s)
        limit = f"budget {cfg.latency_budget_s:g} s, {cfg.latency_budget_denied_s:g} s without GNSS"
    how = f"DPR literal {' / '.join(cfg.candidates)} ({', '.join(words)}): {limit}"
    policy = "queue" if scenario.timing.busy_core == "queue" else "drop"
    return DprCore(latency, power, load, *budgets, policy, criterion=cfg.budget, energy_j=energy), how


def processor_model(scenario: Scenario) -> ProcessorModel | None:
    """The processor the scenario's rtl-* pipelines run their other stages on (``timing.processor``,
    with ``timing.processor_factor`` when given), or None for the classifier's time alone."""
    timing = scenario.timing
    if timing.processor == "none":
        return None
    model = load_processor()
    return model if timing.processor_factor is None else replace(model, factor=timing.processor_factor)


def _with_processor(
    scenario: Scenario,
    pipelines: list[PipelineSpec],
    reference: MapTile,
    grid: MatchingGrid,
    camera: CameraModel,
    poses: Sequence[TrajectoryPoint],
) -> list[PipelineSpec]:
    """The rtl-* pipelines with the processor of their other stages: each frame takes its seconds for
    its own work (:class:`~harness.hw.processor.FrameWork`); a DPR policy expects a nominal frame's, a
    nadir frame at the median height on the matching grid, searched at the prediction's floor
    (:func:`~harness.hw.processor.nominal_work`), which the timing note gives; the others unchanged."""
    processor = processor_model(scenario)
    if processor is None:
        return pipelines
    config = AvlConfig()
    height = float(np.median([p.alt_m for p in poses]))
    work = nominal_work(
        camera.nadir_footprint_m(height), reference.gsd_m * grid.decimation, config.n_sigma, config.min_sigma_m
    )
    note = f" + {processor.describe(work)} for a nominal frame, each frame its own work"
    out = []
    for spec in pipelines:
        if not spec.detector.name.startswith(RTL_PREFIX):
            out.append(spec)
            continue
        core = None if spec.dpr is None else replace(spec.dpr, processor_s=processor.frame_seconds(work))
        out.append(replace(spec, timing=spec.timing + note, dpr=core, processor=processor))
    return out


def _pipelines(scenario: Scenario, camera: CameraModel) -> list[PipelineSpec]:
    """The compared pipelines; unknown detector names are scenario errors."""
    out = []
    model = scenario_model(scenario)
    for item, (name, matcher) in zip(scenario.pipelines.compare, scenario.pipelines.entries(), strict=True):
        every = scenario.timing.rtl_stream_every
        streaming = every > 0 and architecture_of(name) is not None and not is_literal(name)
        try:
            detector = streamed_detector(name, every, model) if streaming else make_detector(name, model)
        except HarnessError as exc:
            raise ScenarioError(f"{scenario.source_path}: pipelines.compare: {exc}") from None
        label = (item if "/" in item else f"{name}/{matcher}") + (f" [stream 1/{every}]" if streaming else "")
        if name == DPR_DETECTOR:
            core, timing = _dpr_core(scenario, camera)
            out.append(PipelineSpec(label, detector, matcher, max(core.latency_s.values()), timing, core))
        else:
            latency, timing = _latency(scenario, name, camera)
            out.append(PipelineSpec(label, detector, matcher, latency, timing))
    return out
