"""Scenario files: TOML validated into typed, frozen objects.

Every field states its default, range and unit next to it. Unknown keys are rejected. A
problem becomes a :class:`~harness.errors.ScenarioError` whose message names the file, the
key path and what is allowed. Degrees appear only here, at the file edge (``*_deg`` fields);
the ``*_rad`` properties give radians to the rest of the harness.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic.fields import FieldInfo

from harness.errors import HarnessError, ScenarioError
from harness.resources import SCENARIOS_DIR, shipped_or_path

__all__ = [
    "Scenario",
    "MapConfig",
    "FlightConfig",
    "CameraConfig",
    "PipelinesConfig",
    "OutputConfig",
    "GnssConfig",
    "ImuConfig",
    "BaroConfig",
    "TimingConfig",
    "load_scenario",
    "list_scenarios",
    "resolve_scenario",
]

Latitude = Annotated[float, Field(ge=-90.0, le=90.0)]
Longitude = Annotated[float, Field(ge=-180.0, le=180.0)]
HeightAgl = Annotated[float, Field(ge=30.0, le=5000.0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _relative_to_scenario(value: Path, info: ValidationInfo) -> Path:
    """A path written in the scenario, resolved against the scenario file's folder."""
    base = Path((info.context or {}).get("base_dir", "."))
    return value if value.is_absolute() else base / value


def _existing_file(value: Path | None, info: ValidationInfo) -> Path | None:
    """Check that a path (relative to the scenario file's folder) names an existing file."""
    if value is not None and not _relative_to_scenario(value, info).is_file():
        raise ValueError(f"file not found: {_relative_to_scenario(value, info)}")
    return value


def _existing_dir(value: Path | None, info: ValidationInfo) -> Path | None:
    """Check that a path (relative to the scenario file's folder) names an existing folder."""
    if value is not None and not _relative_to_scenario(value, info).is_dir():
        raise ValueError(f"folder not found: {_relative_to_scenario(value, info)}")
    return value


class MapConfig(_Strict):
    """The reference map tile and the imagery the camera sees."""

    source: Literal["synthetic", "file"] = Field(
        "synthetic", description="'synthetic' (procedural tile, the default) or 'file' (map.path)"
    )
    path: Path | None = Field(
        None,
        description="GeoTIFF, or PNG/JPEG with a world file; relative to the scenario file; "
        "required when source = 'file'",
    )
    crs: str | None = Field(None, description="CRS of a PNG/JPEG world-file image, e.g. 'EPSG:31983'")
    center_deg: tuple[Latitude, Longitude] = Field(
        (-23.2, -45.9), description="synthetic tile centre [lat, lon] in degrees"
    )
    gsd_m: float = Field(0.5, ge=0.1, le=5.0, description="synthetic ground sample distance, m/px")
    size_px: tuple[Annotated[int, Field(ge=256, le=16384)], Annotated[int, Field(ge=256, le=16384)]] = Field(
        (8192, 8192), description="synthetic tile [width, height] in pixels, 256..16384 each"
    )
    camera_imagery: Literal["same", "other-season", "file"] = Field(
        "same",
        description="what the camera sees: 'same' as the map, the synthetic 'other-season' tile, "
        "or 'file' (map.camera_path, co-registered with the map)",
    )
    camera_path: Path | None = Field(
        None, description="co-registered GeoTIFF the camera sees when camera_imagery = 'file'"
    )
    registration_sigma_m: float | None = Field(
        None,
        ge=0.0,
        le=100.0,
        description="1-sigma horizontal error (m) of the map's georeference relative to the world the camera "
        "sees (co-registration of two dates or sensors); the filter holds it as a state. Default: 0 for the "
        "synthetic tile (exact by construction), one map pixel for a file map",
    )

    _check_paths = field_validator("path", "camera_path")(_existing_file)

    @model_validator(mode="after")
    def _consistent(self) -> MapConfig:
        if self.source == "file" and self.path is None:
            raise ValueError("source = 'file' needs map.path (a GeoTIFF or an image with a world file)")
        if self.source == "synthetic" and self.path is not None:
            raise ValueError("map.path is given but source = 'synthetic'; set source = 'file' to use it")
        if self.camera_imagery == "file" and self.camera_path is None:
            raise ValueError("camera_imagery = 'file' needs map.camera_path")
        if self.camera_imagery == "other-season" and self.source != "synthetic":
            raise ValueError(
                "camera_imagery = 'other-season' exists only for the synthetic tile; "
                "for a file map use camera_imagery = 'file' with map.camera_path"
            )
        return self

    @property
    def center_rad(self) -> tuple[float, float]:
        """Synthetic tile centre (lat, lon) in radians."""
        return math.radians(self.center_deg[0]), math.radians(self.center_deg[1])


class FlightConfig(_Strict):
    """How the aircraft flies: JSBSim (waypoints with a commanded airspeed, or a JSBSim script), or a
    recorded flight log replayed as the truth."""

    source: Literal["jsbsim", "log"] = Field(
        "jsbsim", description="'jsbsim': fly waypoints or a script; 'log': replay flight.log as the truth"
    )
    log: Path | None = Field(
        None,
        description="flight log replayed when source = 'log': a MAVLink telemetry log (.tlog) or an ArduPilot "
        "DataFlash log (.bin), relative to the scenario",
    )
    start_s: float = Field(0.0, ge=0.0, description="replayed window: start, s after the log's first position")
    end_s: float | None = Field(None, gt=0.0, description="replayed window: end, s after the log's first position")
    max_gap_s: float = Field(
        1.0, gt=0.0, le=60.0, description="longest gap allowed between position or attitude samples of the log, s"
    )
    log_sysid: int | None = Field(
        None, ge=1, le=255, description="MAVLink system id replayed from a tlog (default: the first with positions)"
    )

    aircraft: str = Field("c172x", description="JSBSim aircraft name (see 'harness list')")
    aircraft_dir: Path | None = Field(None, description="folder holding <aircraft>/<aircraft>.xml for a user aircraft")
    speed_mps: float = Field(45.0, ge=15.0, le=250.0, description="commanded true airspeed, m/s")
    waypoints_deg: list[tuple[Latitude, Longitude, HeightAgl]] | None = Field(
        None,
        min_length=2,
        description="[[lat, lon, alt_m], ...]: degrees, and metres above the flat terrain (30..5000); at least 2",
    )
    script: Path | None = Field(
        None, description="JSBSim script file flown instead of waypoints (relative to the scenario)"
    )
    truth_rate_hz: float = Field(120.0, ge=100.0, le=1000.0, description="truth recording rate, Hz")
    max_duration_s: float | None = Field(
        None, gt=0.0, le=7200.0, description="stop after this many seconds of sim time"
    )

    _check_paths = field_validator("script", "log")(_existing_file)
    _check_dirs = field_validator("aircraft_dir")(_existing_dir)

    @model_validator(mode="after")
    def _one_definition(self) -> FlightConfig:
        if self.source == "log":
            if self.log is None:
                raise ValueError("source = 'log' needs flight.log (a .tlog or DataFlash .bin file)")
            if self.waypoints_deg is not None or self.script is not None:
                raise ValueError("source = 'log' replays flight.log: remove flight.waypoints_deg and flight.script")
        elif self.log is not None:
            raise ValueError("flight.log is given but source = 'jsbsim'; set source = 'log' to replay it")
        elif (self.waypoints_deg is None) == (self.script is None):
            raise ValueError("give exactly one of flight.waypoints_deg (at least 2) or flight.script")
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"flight.end_s ({self.end_s}) must be after flight.start_s ({self.start_s})")
        return self


class CameraConfig(_Strict):
    """A downward camera rendered from the imagery at the true pose: a Brown-Conrady lens, its own
    pixel sampling and optics blur, vignetting, auto exposure, white balance and sensor noise."""

    fov_deg: float = Field(60.0, ge=5.0, le=120.0, description="horizontal field of view, degrees")
    size_px: tuple[Annotated[int, Field(ge=32, le=4096)], Annotated[int, Field(ge=32, le=4096)]] = Field(
        (320, 240), description="[width, height] in pixels, 32..4096 each"
    )
    rate_hz: float = Field(2.0, gt=0.0, le=30.0, description="frame rate, Hz")
    mount_deg: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="camera mounting [roll, pitch, yaw] relative to nadir-looking, degrees, each within +-45",
    )
    exposure_s: float = Field(
        0.004,
        ge=1e-5,
        le=0.1,
        description="exposure time, s, at which the camera reproduces the imagery's levels (sets motion blur); "
        "auto exposure scales it",
    )
    motion_blur: bool = Field(True, description="blur along the ground motion during the exposure")
    noise_std_dn: float = Field(
        2.0, ge=0.0, le=50.0, description="read noise standard deviation, sensor DN (before gain and gamma)"
    )
    full_well_e: float = Field(
        10000.0,
        ge=0.0,
        le=1e6,
        description="electrons at full scale (255 DN); sets the shot noise, sqrt(electrons); 0: no shot noise",
    )
    gain: float = Field(1.0, ge=0.1, le=4.0, description="radiometric gain (multiplies DN)")
    offset_dn: float = Field(0.0, ge=-100.0, le=100.0, description="radiometric offset, DN")
    gamma: float = Field(1.0, ge=0.2, le=5.0, description="radiometric gamma (out = in ** gamma)")
    k1: float = Field(-0.05, ge=-1.0, le=1.0, description="Brown-Conrady radial distortion k1 (OpenCV, normalised)")
    k2: float = Field(0.01, ge=-1.0, le=1.0, description="radial distortion k2 (OpenCV, normalised coordinates)")
    k3: float = Field(0.0, ge=-1.0, le=1.0, description="radial distortion k3 (OpenCV, normalised coordinates)")
    p1: float = Field(0.0, ge=-0.05, le=0.05, description="tangential distortion p1 (OpenCV, normalised)")
    p2: float = Field(0.0, ge=-0.05, le=0.05, description="tangential distortion p2 (OpenCV, normalised)")
    psf_sigma_px: float = Field(
        0.5, ge=0.0, le=5.0, description="optics blur: Gaussian point-spread sigma, camera pixels (0: none)"
    )
    vignetting: float = Field(
        0.25,
        ge=0.0,
        le=1.0,
        description="strength of the cos^4 falloff: gain 1 - v (1 - cos^4 theta) at field angle theta "
        "(1: the natural cos^4 law, 0: none)",
    )
    auto_exposure: bool = Field(
        True,
        description="scale the exposure time (exposure_s / 4 .. 4 exposure_s) to bring the mean level to "
        "ae_target_dn; motion blur follows the exposure time",
    )
    ae_target_dn: float = Field(110.0, ge=10.0, le=245.0, description="auto-exposure target mean level, sensor DN")
    ae_time_constant_s: float = Field(
        0.5, ge=0.0, le=60.0, description="auto-exposure response time constant, s (0: each frame meters the last)"
    )
    white_balance_gains: tuple[
        Annotated[float, Field(ge=0.25, le=4.0)],
        Annotated[float, Field(ge=0.25, le=4.0)],
        Annotated[float, Field(ge=0.25, le=4.0)],
    ] = Field((1.0, 1.0, 1.0), description="[red, green, blue] white-balance gains, each 0.25..4")
    white_balance_error: float = Field(
        0.02,
        ge=0.0,
        le=0.5,
        description="1-sigma relative error of the red and blue white-balance gains, drawn once per flight",
    )

    @field_validator("mount_deg")
    @classmethod
    def _small_mount(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(abs(a) > 45.0 for a in value):
            raise ValueError("each mounting angle must lie within -45..45 degrees")
        return value

    @model_validator(mode="after")
    def _monotonic_distortion(self) -> CameraConfig:
        # The radial factor r (1 + k1 r^2 + k2 r^4 + k3 r^6) must grow with r out to the image corner
        # (and 10 % beyond), or two field angles would land on the same pixel.
        half_w = math.tan(self.fov_rad / 2.0)
        r_corner = half_w * math.hypot(1.0, self.size_px[1] / self.size_px[0])
        r = [1.1 * r_corner * i / 200 for i in range(201)]
        slope = [1 + 3 * self.k1 * x**2 + 5 * self.k2 * x**4 + 7 * self.k3 * x**6 for x in r]
        if min(slope) <= 0.0:
            raise ValueError(
                f"k1, k2, k3 fold the image: the radial distortion must grow with the radius out to the "
                f"corner (normalised radius {r_corner:.3f})"
            )
        return self

    @property
    def fov_rad(self) -> float:
        """Horizontal field of view of the undistorted (pinhole) model, radians."""
        return math.radians(self.fov_deg)

    @property
    def distortion(self) -> tuple[float, float, float, float, float]:
        """Distortion coefficients in OpenCV's order (k1, k2, p1, p2, k3)."""
        return self.k1, self.k2, self.p1, self.p2, self.k3

    @property
    def mount_rad(self) -> tuple[float, float, float]:
        """Mounting (roll, pitch, yaw) relative to nadir-looking, radians."""
        r, p, y = (math.radians(a) for a in self.mount_deg)
        return r, p, y


class PipelinesConfig(_Strict):
    """The pipelines compared on the same flight: an edge detector and a matcher each."""

    compare: list[str] = Field(
        ["svr-float", "svr-fixed", "canny", "sobel"],
        min_length=1,
        description="edge detectors ('harness list' shows them), each optionally '/ccorr' or '/ncc'",
    )
    matcher: Literal["ccorr", "ncc"] = Field(
        "ncc", description="default matcher: 'ccorr' (the paper's plain correlation) or 'ncc' (normalised)"
    )
    svr_model: Path | None = Field(
        None,
        description="SVR model JSON for the svr-* and rtl-* detectors, as 'harness train --model' writes it "
        "(relative to this file); default: the shipped model",
    )

    capture_peak_ratio: float = Field(
        1.0,
        ge=1.0,
        description="best / second-best correlation peak a visual fix needs while the filter's 99 % gate is "
        "wider than the matcher's exclusion radius, so that the filter cannot judge the peak itself "
        "(1: no demand beyond the matcher's own 1.2)",
    )

    _check_model = field_validator("svr_model")(_existing_file)

    def entries(self) -> list[tuple[str, Literal["ccorr", "ncc"]]]:
        """(detector, matcher) per compared pipeline."""
        out: list[tuple[str, Literal["ccorr", "ncc"]]] = []
        for item in self.compare:
            detector, _, suffix = item.partition("/")
            out.append((detector, "ccorr" if suffix == "ccorr" else "ncc" if suffix else self.matcher))
        return out

    @field_validator("compare")
    @classmethod
    def _matcher_suffix(cls, value: list[str]) -> list[str]:
        for item in value:
            _, slash, matcher = item.partition("/")
            if slash and matcher not in ("ccorr", "ncc"):
                raise ValueError(f"{item!r}: the matcher after '/' must be 'ccorr' or 'ncc'")
        if len(set(value)) != len(value):
            raise ValueError("each pipeline may appear once")
        return value


class TimeWindow(_Strict):
    """A span of sim time [start_s, end_s)."""

    start_s: float = Field(ge=0.0, description="start, s since scenario start")
    end_s: float = Field(gt=0.0, description="end, s since scenario start (after start_s)")

    @model_validator(mode="after")
    def _ordered(self) -> TimeWindow:
        if self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be after start_s ({self.start_s})")
        return self


class ScintillationConfig(TimeWindow):
    """Scintillation of given strength on every link during a window (vertical S4, slant-scaled)."""

    s4: float = Field(ge=0.0, le=1.5, description="vertical S4 index (0..1.5)")
    tau0_s: float = Field(0.5, gt=0.01, le=10.0, description="decorrelation time of the fading, s")


class BubbleConfig(_Strict):
    """Equatorial plasma bubbles over Brazil (the sheet's climatology; local time of day in hours)."""

    peak_s4: float = Field(0.9, ge=0.0, le=1.5, description="vertical S4 at a band's core")
    overhead_local_h: float = Field(
        22.0, ge=0.0, le=30.0, description="local time (h) when a band's centre passes over the map centre"
    )
    width_km: float = Field(150.0, gt=10.0, le=1000.0, description="band width (FWHM), km")
    spacing_km: float = Field(800.0, gt=100.0, le=3000.0, description="band spacing east-west, km")
    tau0_s: float = Field(0.5, gt=0.01, le=10.0, description="decorrelation time of the fading, s")


class JammerConfig(TimeWindow):
    """A point jammer on or near the ground."""

    position_deg: tuple[Latitude, Longitude] = Field(description="[lat, lon] in degrees")
    alt_m: float = Field(0.0, ge=-100.0, le=10000.0, description="height above the terrain, m")
    power_w: float = Field(0.1, gt=0.0, le=10000.0, description="transmitted power, W")
    gain_dbi: float = Field(0.0, ge=-30.0, le=30.0, description="jammer antenna gain, dBi")
    kind: Literal["wideband", "matched", "cw"] = Field("wideband", description="spectrum: wideband, matched or cw")
    start_s: float = Field(0.0, ge=0.0, description="switched on at, s")
    end_s: float = Field(1e9, gt=0.0, description="switched off at, s")


class SpooferConfig(TimeWindow):
    """A takeover at start_s, then an acceleration-limited horizontal drag-off and a clock ramp."""

    start_s: float = Field(ge=0.0, description="takeover time, s")
    end_s: float = Field(1e9, gt=0.0, description="spoofer switched off, s")
    accel_mps2: float = Field(0.05, gt=0.0, le=5.0, description="drag acceleration, m/s^2")
    max_speed_mps: float = Field(2.0, gt=0.0, le=100.0, description="drag speed limit, m/s")
    clock_ramp_ns_per_s: float = Field(30.0, ge=0.0, le=1000.0, description="clock ramp, ns/s")
    direction_deg: float = Field(0.0, ge=-360.0, le=360.0, description="drag direction, degrees from north")


class GnssConfig(_Strict):
    """The GNSS receiver and what degrades it."""

    rate_hz: float = Field(5.0, gt=0.0, le=50.0, description="fix rate, Hz")
    mask_deg: float = Field(10.0, ge=0.0, le=45.0, description="elevation mask, degrees")
    constellation: Literal["gps-ed259", "gps-ed259+walker24"] = Field(
        "gps-ed259", description="'gps-ed259' (24 GPS) or 'gps-ed259+walker24' (48, denser)"
    )
    start_local_h: float = Field(
        14.0, ge=0.0, lt=24.0, description="local time of day at scenario start, hours (sets the ionosphere)"
    )
    utc_offset_h: float = Field(-3.0, ge=-12.0, le=14.0, description="local time minus UTC, hours (Brazil: -3)")
    outages: list[TimeWindow] = Field([], description="windows of full GNSS denial")
    scintillation: list[ScintillationConfig] = Field([], description="windows of given S4 on every link")
    bubbles: BubbleConfig | None = Field(None, description="plasma-bubble field (Brazil climatology)")
    jammers: list[JammerConfig] = Field([], description="point jammers")
    spoofer: SpooferConfig | None = Field(None, description="a drag-off spoofer")


class ImuConfig(_Strict):
    """The inertial measurement unit (grade profiles in harness.sensors.imu)."""

    grade: Literal["consumer", "industrial", "tactical"] = Field(
        "industrial", description="'consumer' (MPU-6000 class), 'industrial' (ADIS16448), 'tactical' (ADIS16488)"
    )
    rate_hz: float = Field(200.0, ge=50.0, le=1000.0, description="sample rate, Hz")
    source: Literal["simulated", "log"] = Field(
        "simulated",
        description="'simulated': synthesised from the trajectory with this grade's errors; 'log': the IMU "
        "recorded in flight.log (needs flight.source = 'log'), resampled to rate_hz; grade is then what the "
        "filter assumes of it",
    )


class BaroConfig(_Strict):
    """The barometric altimeter."""

    rate_hz: float = Field(25.0, gt=0.0, le=200.0, description="sample rate, Hz")
    noise_m: float = Field(0.5, ge=0.0, le=20.0, description="white noise, m")
    bias_sigma_m: float = Field(2.0, ge=0.0, le=100.0, description="slow bias (Gauss-Markov) sigma, m")
    bias_tau_s: float = Field(300.0, gt=0.0, le=1e5, description="bias correlation time, s")


class TimingConfig(_Strict):
    """How long a visual fix takes to reach the filter, per kind of pipeline.

    Software detectors use a fixed latency (so results do not depend on the machine; the
    measured wall time is reported beside it). RTL detectors use the cycles of a camera frame
    (measured in simulation) x clock period, plus the DPR run time, plus (``processor``) the
    frame's orthorectification, gray, Otsu and correlation on the ZYNQ's Cortex-A9
    (:mod:`harness.hw.processor`).
    """

    software_latency_s: float = Field(0.05, ge=0.0, le=30.0, description="latency of a software fix, s")
    clock_ns: dict[str, float] = Field(
        {}, description="clock period per architecture (N1, N3, N9, ROM), ns; default: set by 'clock'"
    )
    clock: Literal["paper", "estimate"] = Field(
        "paper",
        description="clock periods not given in clock_ns: 'paper' (the paper's; ROM: 10 ns), or 'estimate' (ours: "
        "Yosys sta's cells-only critical path of the synthesised netlist x routing_factor; needs Yosys)",
    )
    routing_factor: float = Field(
        2.0, ge=1.0, le=10.0, description="clock = estimate: the critical path's cell delay is multiplied by this"
    )
    dpr: bool = Field(False, description="add the paper's DPR run time and use its clock periods with DPR")
    rtl_stream_every: int = Field(
        0,
        ge=0,
        le=100000,
        description="rtl-* pipelines of the binary cores: push every N-th frame pixel by pixel through the VHDL "
        "streaming wrapper in GHDL (0 = never; classify from the 512-window characterisation); the rtl-*-literal "
        "ones and rtl-dpr have no streaming wrapper and always use their characterisation",
    )
    processor: Literal["none", "cortex-a9"] = Field(
        "none",
        description="rtl-* pipelines: 'none', the classifier's time alone (as the paper's latencies count it, and "
        "as the software pipelines' fixed latency leaves the processor out), or 'cortex-a9': plus the processor "
        "stages around it (orthorectify, gray, Otsu, correlation) on the ZYNQ's Cortex-A9, measured software "
        "time x a calibrated factor (harness processor)",
    )
    processor_factor: float | None = Field(
        None,
        gt=0.0,
        le=1e4,
        description="processor = 'cortex-a9': processor seconds per second measured on the reference machine; "
        "default: the committed calibration on the PYNQ-Z1's software remap (an upper bound)",
    )
    busy_core: Literal["drop", "queue", "unlimited"] = Field(
        "drop",
        description="one core per pipeline processes one frame at a time; a frame captured while it is busy "
        "is 'drop'ped, or 'queue'd (its fix is older when used), or 'unlimited': every frame is processed "
        "with the fixed latency, as if by a core of its own",
    )

    @field_validator("clock_ns")
    @classmethod
    def _known_architectures(cls, value: dict[str, float]) -> dict[str, float]:
        for arch, period in value.items():
            if arch not in ("N1", "N3", "N9", "ROM"):
                raise ValueError(f"unknown architecture {arch!r}; allowed: N1, N3, N9, ROM")
            if not 0.1 <= period <= 1e6:
                raise ValueError(f"clock period of {arch} must lie within 0.1..1e6 ns, got {period}")
        return value


class DprConfig(_Strict):
    """The ``rtl-dpr`` pipeline: one reconfigurable region holding the paper-literal N1, N3 or N9
    (``svm_literal``), chosen per frame (the paper's Sel_NeuronMode): the lowest-power candidate whose
    latency fits the frame's budget, else the fastest; or, ``budget = "energy"``, the fastest whose
    classifier energy per frame fits the frame's energy budget, else the least energy. Candidates fly
    at the paper's clock periods with DPR (or ``timing.clock_ns`` / ``clock``), with its power figures
    with DPR. The region is one core: a frame captured while it is busy is dropped, or waits with
    ``timing.busy_core = "queue"``."""

    candidates: list[Literal["N1", "N3", "N9"]] = Field(
        ["N1", "N3"], min_length=1, description="architectures the region may hold (default: the paper's Option A)"
    )
    budget: Literal["latency", "energy"] = Field(
        "latency",
        description="what a frame's budget limits: 'latency', the lowest-power candidate whose classifier seconds "
        "fit it (else the fastest); 'energy', the fastest whose classifier energy per frame fits it (else the "
        "least energy)",
    )
    latency_budget_s: float = Field(
        2.5, gt=0.0, le=3600.0, description="classifier seconds a frame may take while GNSS positions arrive"
    )
    latency_budget_denied_s: float = Field(
        1.8, gt=0.0, le=3600.0, description="... while none arrived in the last second (outage, jamming), s"
    )
    energy_budget_mj: float = Field(
        15.0, gt=0.0, le=1e6, description="budget = 'energy': classifier mJ a frame may take while GNSS arrives"
    )
    energy_budget_denied_mj: float = Field(
        20.0, gt=0.0, le=1e6, description="... while none arrived in the last second (outage, jamming), mJ"
    )
    bitstream: Literal["region-share", "paper"] = Field(
        "region-share",
        description="partial bitstream size: the region's share of the XC7Z020's bitstream, or the paper's figures",
    )
    configuration_bytes_per_s: float = Field(
        400e6, gt=0.0, le=1e11, description="configuration port bandwidth (ICAPE2: 32 bit at 100 MHz), bytes/s"
    )

    @field_validator("candidates")
    @classmethod
    def _each_once(cls, value: list[str]) -> list[str]:
        if len(set(value)) != len(value):
            raise ValueError(f"each architecture at most once, got {value}")
        return value


class FusionConfig(_Strict):
    """How the INS/GNSS/vision filter treats the visual fixes."""

    vision_with_gnss: Literal["calibrate", "navigate"] = Field(
        "calibrate",
        description="while GNSS is in use and no less accurate than a fix: 'calibrate' lets the fix update only "
        "its own error states (map registration, matcher); 'navigate' lets it move the position as well",
    )
    gate_probability: float = Field(
        0.99, ge=0.9, le=0.99999, description="chi-square probability of every measurement's innovation gate"
    )
    vision_reacquire_count: int = Field(
        3,
        ge=1,
        le=50,
        description="consecutive mutually consistent rejected fixes that re-acquire a filter that has drifted",
    )


class OutputConfig(_Strict):
    """What a run records beyond its tables."""

    rerun: bool = Field(True, description="write run.rrd (Rerun recording)")
    plots: bool = Field(True, description="write the run's PNG plots (sweeps turn them off)")
    rerun_every: int = Field(
        10, ge=1, le=10000, description="log camera images, edges and correlation surfaces every N-th frame"
    )


class Scenario(_Strict):
    """One mission: the map, the flight, the sensors, and the seed of all randomness."""

    name: str = Field(pattern=r"^[a-z0-9][a-z0-9_-]*$", description="lower-case id used in result folders")
    description: str = Field("", description="what this scenario tests")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of every random component")
    map: MapConfig = Field(default_factory=MapConfig)
    flight: FlightConfig
    camera: CameraConfig = Field(default_factory=CameraConfig)
    pipelines: PipelinesConfig = Field(default_factory=PipelinesConfig)
    gnss: GnssConfig = Field(default_factory=GnssConfig)
    imu: ImuConfig = Field(default_factory=ImuConfig)
    baro: BaroConfig = Field(default_factory=BaroConfig)
    timing: TimingConfig = Field(default_factory=TimingConfig)
    dpr: DprConfig = Field(default_factory=DprConfig)
    fusion: FusionConfig = Field(default_factory=FusionConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)

    _source_path: Path | None = PrivateAttr(None)

    @model_validator(mode="after")
    def _recorded_imu_needs_a_log(self) -> Scenario:
        if self.imu.source == "log" and self.flight.source != "log":
            raise ValueError(
                "imu.source = 'log' uses the IMU recorded in flight.log: it needs flight.source = 'log'; "
                "with a JSBSim flight use imu.source = 'simulated'"
            )
        return self

    @property
    def source_path(self) -> Path | None:
        """The TOML file this scenario was read from."""
        return self._source_path

    @property
    def base_dir(self) -> Path:
        """Folder against which relative paths in the scenario resolve."""
        return self._source_path.parent if self._source_path else Path.cwd()

    def resolve(self, path: Path) -> Path:
        """An absolute path for a path written in the scenario file."""
        return path if path.is_absolute() else (self.base_dir / path).resolve()

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scenario:
        """A copy with ``overrides`` (nested like the TOML file, e.g. ``{"seed": 3, "gnss":
        {"outages": []}}``) merged in and validated like the scenario file: a bad key or value
        raises ScenarioError naming it. Same source file, so relative paths still resolve."""
        data = _merged(self.model_dump(), overrides)
        try:
            copy = Scenario.model_validate(data, context={"base_dir": self.base_dir})
        except ValidationError as exc:
            where = f"{self._source_path or self.name} (overrides)"
            raise ScenarioError(_format_errors(Path(where), exc)) from None
        copy._source_path = self._source_path
        return copy

    def normalised(self) -> dict[str, Any]:
        """All fields with defaults filled in, as plain JSON-able values."""
        return self.model_dump(mode="json")

    def run_stem(self) -> str:
        """``<name>-<hash>``: the name of this scenario's run folder."""
        return f"{self.name}-{self.content_hash()}"

    def named_files(self) -> dict[str, Path]:
        """Every file the scenario names, resolved, by its key: map, camera imagery, JSBSim script,
        flight log, SVR model, and a user aircraft's definition."""
        found = {
            "map.path": self.map.path,
            "map.camera_path": self.map.camera_path,
            "flight.script": self.flight.script,
            "flight.log": self.flight.log,
            "pipelines.svr_model": self.pipelines.svr_model,
        }
        aircraft = self.flight.aircraft
        if self.flight.aircraft_dir is not None:
            found["flight.aircraft_dir"] = self.flight.aircraft_dir / aircraft / f"{aircraft}.xml"
        return {key: self.resolve(path) for key, path in found.items() if path is not None}

    def content_hash(self) -> str:
        """12 hex digits of SHA-256 over the settings that differ from their defaults (so the key order,
        comments, and defaults written out or left out do not matter, and a new setting with a default
        leaves every existing scenario's hash alone) and over the contents of every file the scenario
        names (:meth:`named_files`: an edited map, log or model is another scenario)."""
        files = {key: _file_sha256(path) for key, path in self.named_files().items()}
        settings = self.model_dump(mode="json", exclude_defaults=True)
        text = json.dumps({"settings": settings, "files": files}, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


def _file_sha256(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes, remembered while its size and modification time stay the same."""
    stat = path.stat()
    return _sha256_of(path, stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _sha256_of(path: Path, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _merged(base: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``overrides`` merged in: nested tables merge key by key, other values replace."""
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def _describe(model: type[BaseModel], loc: tuple[int | str, ...]) -> tuple[FieldInfo | None, list[str]]:
    """The FieldInfo at ``loc`` (if any) and the keys allowed in the innermost model reached."""
    allowed = list(model.model_fields)
    info: FieldInfo | None = None
    current: Any = model
    for part in loc:
        if isinstance(part, int) or not (isinstance(current, type) and issubclass(current, BaseModel)):
            break
        if part not in current.model_fields:
            allowed = list(current.model_fields)
            info = None
            break
        info = current.model_fields[part]
        allowed = list(current.model_fields)
        annotation = info.annotation
        current = annotation if isinstance(annotation, type) else None
    return info, allowed


def _format_errors(path: Path, exc: ValidationError) -> str:
    lines = [f"{path}: invalid scenario ({exc.error_count()} problem{'s' if exc.error_count() > 1 else ''})"]
    for err in exc.errors():
        loc = tuple(p for p in err["loc"] if p != "__root__")
        key = ".".join(str(p) for p in loc) or "(top level)"
        info, allowed = _describe(Scenario, loc)
        if err["type"] == "extra_forbidden":
            message = f"unknown key; allowed keys here: {', '.join(allowed)}"
        elif err["type"] == "missing":
            message = "required key is missing"
            if info is not None and info.description:
                message += f" ({info.description})"
        else:
            message = str(err["msg"]).removeprefix("Value error, ")
            if info is not None and info.description:
                message += f"; expected: {info.description}"
        lines.append(f"  {key}: {message}")
    return "\n".join(lines)


def resolve_scenario(ref: str | Path) -> Path:
    """The scenario file ``ref`` names: an existing path, else a shipped scenario's name
    (``default``, ``cross-date-idaho``; see :func:`harness.resources.scenario_names`)."""
    try:
        return shipped_or_path(ref, SCENARIOS_DIR, "scenario")
    except HarnessError as exc:
        raise ScenarioError(str(exc)) from None


def load_scenario(ref: str | Path) -> Scenario:
    """Read and validate a scenario TOML file, given by path or by a shipped scenario's name;
    raises ScenarioError naming the file and key."""
    path = resolve_scenario(ref)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: scenario file not found") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read scenario file: {exc.strerror}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    data.setdefault("name", path.stem)
    try:
        scenario = Scenario.model_validate(data, context={"base_dir": path.parent})
    except ValidationError as exc:
        raise ScenarioError(_format_errors(path, exc)) from None
    scenario._source_path = path.resolve()
    return scenario


def list_scenarios(folder: Path) -> list[tuple[Path, Scenario | ScenarioError]]:
    """Every ``*.toml`` in ``folder``, each with its scenario or the error that stops it loading."""
    found: list[tuple[Path, Scenario | ScenarioError]] = []
    for path in sorted(folder.glob("*.toml")):
        try:
            found.append((path, load_scenario(path)))
        except ScenarioError as exc:
            found.append((path, exc))
    return found
