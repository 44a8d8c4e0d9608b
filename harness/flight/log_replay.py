"""A recorded flight as the truth: read a MAVLink telemetry log (``.tlog``) or an ArduPilot DataFlash
log (``.bin``) with pymavlink, and build a :class:`~harness.flight.trajectory.Trajectory` from it.

What is read: the autopilot's own position and attitude estimate, which is what a log holds of the
vehicle's motion: ``GLOBAL_POSITION_INT`` (latitude, longitude, ``relative_alt``: height above home)
and ``ATTITUDE`` from a tlog, on the autopilot clock ``time_boot_ms``; ``POS`` (``Lat``, ``Lng``,
``RelHomeAlt``, or in older logs ``Alt`` above the first sample) and ``ATT`` (``Roll``, ``Pitch``,
``Yaw``) from a DataFlash log, on ``TimeUS`` (``TimeMS`` before 2015; logs older than ``POS`` give
their 3-D GPS fixes instead: ``GPS`` ``Lat``, ``Lng``, ``RelAlt``, on ``T``). The height above
home becomes the height above the harness's flat terrain (at 0 m above the ellipsoid).

How the trajectory is built, at the scenario's truth rate, over the window asked for:

* position: a C2 cubic spline through the samples in an Earth-fixed frame (ENU at the first sample,
  a rotated ECEF); velocity and acceleration are its derivatives, so they have no kinks. Raw GNSS
  fixes (old DataFlash logs) get a cubic smoothing spline instead, its smoothing chosen by
  generalised cross-validation (scipy ``make_smoothing_spline``): 1 to 2 cm from the fixes of the
  committed real log, its peak acceleration 9 m/s^2 where interpolation gives 28;
* attitude: a C2 rotation spline (scipy ``RotationSpline``) through the attitude samples, whose
  derivative is the body rate relative to the local NED frame;
* specific force ``f = a + 2 w_ie x v - g`` (Earth-frame acceleration, Coriolis, WGS-84 normal
  gravity along the local down) and inertial body rate ``w_nb + C_bn (w_ie + w_en)``, in body
  axes: the readings of an ideal IMU on that motion, consistent with the harness's strapdown
  (:mod:`harness.fusion.strapdown`), so a noise-free IMU integrated from them follows the log.

Bad logs raise :class:`FlightLogError` naming the file and the problem: a truncated last record,
no position or attitude messages, time going backwards, gaps longer than ``max_gap_s``, a window
outside the log.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.errors import FlightError
from harness.flight.trajectory import Trajectory
from harness.fusion.strapdown import OMEGA_IE, normal_gravity, radii
from harness.geo.frames import EnuFrame

__all__ = ["FlightLog", "FlightLogError", "LOG_FORMATS", "read_flight_log", "log_imu_samples", "log_trajectory"]

FloatArray = NDArray[np.float64]

LOG_FORMATS = {".tlog": "MAVLink telemetry log", ".bin": "ArduPilot DataFlash log"}
_MAVLINK1, _MAVLINK2 = 0xFE, 0xFD
_DF_HEAD = b"\xa3\x95"
_DF_FMT_TYPE, _DF_FMT_LENGTH = 0x80, 89
_GPS_3D_FIX = 3


class FlightLogError(FlightError):
    """A flight log that cannot be replayed; the message names the file and the problem."""


@dataclass(frozen=True)
class FlightLog:
    """Position and attitude samples of a log, on the autopilot clock shifted so that the first
    position sample is at 0 s: geodetic position (rad, m above home), roll/pitch/yaw (rad, body ->
    NED, Z-Y-X)."""

    path: Path
    t_pos_s: FloatArray
    lat_rad: FloatArray
    lon_rad: FloatArray
    alt_m: FloatArray
    t_att_s: FloatArray
    rpy_rad: FloatArray
    raw_fixes: bool = False  # the positions are raw GNSS fixes (old DataFlash logs), not a filter's output
    t_imu_s: FloatArray = field(default_factory=lambda: np.zeros(0))  # the log's own IMU, when it has one:
    imu_f_body_mps2: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))  # specific force, body axes
    imu_w_body_rps: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))  # body rate
    imu_type: str = ""  # the message type the IMU samples came from

    @property
    def span_s(self) -> tuple[float, float]:
        """The time both positions and attitudes cover, s."""
        return max(self.t_pos_s[0], self.t_att_s[0]), min(self.t_pos_s[-1], self.t_att_s[-1])


def _mavlink_records(data: bytes, path: Path) -> Iterator[int]:
    """Offsets of the tlog's records (8-byte time, then one MAVLink 1 or 2 packet); FlightLogError on a
    truncated or garbled record."""
    i = 0
    while i < len(data):
        if len(data) - i < 10:
            raise FlightLogError(f"{path}: truncated: {len(data) - i} stray bytes after the last record (byte {i})")
        magic, length = data[i + 8], data[i + 9]
        if magic == _MAVLINK2:
            size = 12 + length + (13 if data[i + 10] & 0x01 else 0)
        elif magic == _MAVLINK1:
            size = 8 + length
        else:
            raise FlightLogError(f"{path}: byte {i + 8} is not the start of a MAVLink packet (0x{magic:02x})")
        if i + 8 + size > len(data):
            raise FlightLogError(
                f"{path}: truncated: the last record (byte {i}) needs {8 + size} bytes, {len(data) - i} are left"
            )
        yield i
        i += 8 + size


def _check_dataflash(data: bytes, path: Path) -> None:
    """Walk a DataFlash log's messages by the lengths its FMT messages declare; FlightLogError on a
    truncated or garbled message."""
    lengths = {_DF_FMT_TYPE: _DF_FMT_LENGTH}
    i = 0
    while i < len(data):
        if data[i : i + 2] != _DF_HEAD or len(data) - i < 3:
            raise FlightLogError(f"{path}: byte {i} is not the start of a DataFlash message")
        kind = data[i + 2]
        if kind not in lengths:
            raise FlightLogError(f"{path}: message type {kind} at byte {i} has no FMT definition before it")
        if i + lengths[kind] > len(data):
            raise FlightLogError(
                f"{path}: truncated: the last message (byte {i}) needs {lengths[kind]} bytes, {len(data) - i} are left"
            )
        if kind == _DF_FMT_TYPE:
            lengths[data[i + 3]] = data[i + 4]
        i += lengths[kind]


@dataclass
class _Samples:
    """Rows read from a log: (time s, lat deg, lon deg, height above home m) and (time s, roll, pitch,
    yaw rad), the message types they came from, and the count of every message type seen."""

    pos: list[tuple[float, ...]]
    att: list[tuple[float, ...]]
    pos_type: str
    att_type: str
    types: dict[str, int]
    system: str = ""
    imu: list[tuple[float, ...]] = field(default_factory=list)  # (time s, fx, fy, fz m/s^2, wx, wy, wz rad/s)
    imu_type: str = ""

    def check(self, path: Path) -> None:
        """FlightLogError when positions or attitudes are missing, listing what the log holds."""
        for name, rows in ((self.pos_type, self.pos), (self.att_type, self.att)):
            if not rows:
                found = ", ".join(f"{k} ({n})" for k, n in sorted(self.types.items())) or "none"
                raise FlightLogError(f"{path}: no {name} messages{self.system}; the messages found: {found}")


def _tlog_samples(path: Path, sysid: int | None) -> _Samples:
    """GLOBAL_POSITION_INT and ATTITUDE of system ``sysid`` (default: the first sending positions)."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = _Samples([], [], "GLOBAL_POSITION_INT", "ATTITUDE", {})
    imu: dict[tuple[str, int], list[tuple[float, ...]]] = {}
    chosen = sysid
    try:
        while (m := log.recv_match(blocking=False)) is not None:
            kind = m.get_type()
            out.types[kind] = out.types.get(kind, 0) + 1
            if kind not in (out.pos_type, out.att_type, *_TLOG_IMU):
                continue
            if kind in _TLOG_IMU:  # kept per system: it may come before the system's first position
                imu.setdefault((kind, m.get_srcSystem()), []).append(_TLOG_IMU[kind](m))
                continue
            if chosen is None and kind == out.pos_type:
                chosen = m.get_srcSystem()
            if m.get_srcSystem() != chosen:
                continue
            t = m.time_boot_ms * 1e-3
            if kind == out.pos_type:
                out.pos.append((t, m.lat * 1e-7, m.lon * 1e-7, m.relative_alt * 1e-3))
            else:
                out.att.append((t, m.roll, m.pitch, m.yaw))
    finally:
        log.close()
    out.system = f" from system {chosen}" if chosen is not None else ""
    if chosen is not None:
        out.imu_type = next((kind for kind in _TLOG_IMU if (kind, chosen) in imu), "")
        out.imu = imu[out.imu_type, chosen] if out.imu_type else []
    return out


# A tlog's IMU messages, preferred first, as (time since boot s, specific force m/s^2, rate rad/s), body axes
_TLOG_IMU: dict[str, Callable[[Any], tuple[float, ...]]] = {
    "HIGHRES_IMU": lambda m: (m.time_usec * 1e-6, m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro),
    "SCALED_IMU": lambda m: (
        m.time_boot_ms * 1e-3,
        *(np.array([m.xacc, m.yacc, m.zacc]) * _MILLI_G),
        m.xgyro * 1e-3,
        m.ygyro * 1e-3,
        m.zgyro * 1e-3,
    ),  # fmt: skip
}
_MILLI_G = 9.80665e-3  # m/s^2 per mg


def _dataflash_time_s(m: Any) -> float:
    """A DataFlash message's time since boot, s: ``TimeUS``, or ``TimeMS`` in logs before 2015."""
    return float(m.TimeUS) * 1e-6 if hasattr(m, "TimeUS") else float(m.TimeMS) * 1e-3


def _dataflash_samples(path: Path) -> _Samples:
    """POS and ATT; logs older than POS: GPS fixes (``Status`` >= 3, time ``T`` since boot, ``RelAlt``)."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), zero_time_base=True)
    pos: list[tuple[float, ...]] = []
    gps: list[tuple[float, ...]] = []
    att: list[tuple[float, ...]] = []
    imu: list[tuple[float, ...]] = []
    types: dict[str, int] = {}
    home_alt: float | None = None
    try:
        while (m := log.recv_match(blocking=False)) is not None:
            kind = m.get_type()
            types[kind] = types.get(kind, 0) + 1
            if kind == "POS":  # without RelHomeAlt (2015-2017 logs): height above the first sample
                if not hasattr(m, "RelHomeAlt") and home_alt is None:
                    home_alt = float(m.Alt)
                height = m.RelHomeAlt if hasattr(m, "RelHomeAlt") else m.Alt - home_alt
                pos.append((_dataflash_time_s(m), m.Lat, m.Lng, height))
            elif kind == "GPS" and m.Status >= _GPS_3D_FIX and hasattr(m, "RelAlt"):
                t = float(m.T) * 1e-3 if hasattr(m, "T") else _dataflash_time_s(m)
                gps.append((t, m.Lat, m.Lng, m.RelAlt))
            elif kind == "ATT":
                att.append((_dataflash_time_s(m), *np.radians([m.Roll, m.Pitch, m.Yaw])))
            elif kind == "IMU" and getattr(m, "I", 0) == 0:  # the first IMU (newer logs: instance I)
                imu.append((_dataflash_time_s(m), m.AccX, m.AccY, m.AccZ, m.GyrX, m.GyrY, m.GyrZ))
    finally:
        log.close()
    if pos or not gps:
        return _Samples(pos, att, "POS", "ATT", types, imu=imu, imu_type="IMU" if imu else "")
    return _Samples(gps, att, "GPS", "ATT", types, imu=imu, imu_type="IMU" if imu else "")


def _checked_times(path: Path, name: str, t: FloatArray, max_gap_s: float) -> None:
    """FlightLogError when ``t`` goes backwards or has gaps longer than ``max_gap_s`` (s)."""
    steps = np.diff(t)
    back = np.flatnonzero(steps < 0.0)
    if back.size:
        k = int(back[0])
        raise FlightLogError(
            f"{path}: time goes backwards in {name}: {t[k]:.3f} s then {t[k + 1]:.3f} s (sample {k + 1}); "
            "an autopilot reboot inside the log? Cut the log before or after it"
        )
    gaps = np.flatnonzero(steps > max_gap_s)
    if gaps.size:
        listed = ", ".join(f"{t[k]:.2f}..{t[k + 1]:.2f} s" for k in gaps[:5]) + (" ..." if gaps.size > 5 else "")
        raise FlightLogError(
            f"{path}: {gaps.size} gap(s) longer than flight.max_gap_s = {max_gap_s:g} s in {name}: {listed}; "
            "choose a window without them (flight.start_s, flight.end_s) or raise flight.max_gap_s"
        )


def read_flight_log(path: Path, *, sysid: int | None = None) -> FlightLog:
    """Read the position and attitude samples of a ``.tlog`` or DataFlash ``.bin`` log (see the module
    docstring); a tlog's system ``sysid``, by default the first that sends positions. Samples with
    the time of the one before are dropped. FlightLogError for a log that cannot be read."""
    suffix = path.suffix.lower()
    if suffix not in LOG_FORMATS:
        known = ", ".join(f"{k} ({v})" for k, v in LOG_FORMATS.items())
        raise FlightLogError(f"{path}: unknown log format {suffix!r}; known: {known}")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise FlightLogError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not data:
        raise FlightLogError(f"{path}: empty file")
    if suffix == ".tlog":
        for _ in _mavlink_records(data, path):
            pass
    else:
        _check_dataflash(data, path)
    samples = _tlog_samples(path, sysid) if suffix == ".tlog" else _dataflash_samples(path)
    samples.check(path)
    pos, att = np.array(samples.pos, dtype=float), np.array(samples.att, dtype=float)
    for name, rows in ((samples.pos_type, pos), (samples.att_type, att)):
        _checked_times(path, name, rows[:, 0], math.inf)
    imu = np.array(samples.imu, dtype=float).reshape(-1, 7)
    if imu.size:
        _checked_times(path, samples.imu_type, imu[:, 0], math.inf)
    pos = pos[np.r_[True, np.diff(pos[:, 0]) > 0.0]]
    att = att[np.r_[True, np.diff(att[:, 0]) > 0.0]]
    imu = imu[np.r_[True, np.diff(imu[:, 0]) > 0.0]] if imu.size else imu
    t0 = pos[0, 0]
    return FlightLog(
        path,
        pos[:, 0] - t0,
        np.radians(pos[:, 1]),
        np.radians(pos[:, 2]),
        pos[:, 3],
        att[:, 0] - t0,
        att[:, 1:4],
        raw_fixes=samples.pos_type == "GPS",
        t_imu_s=imu[:, 0] - t0,
        imu_f_body_mps2=imu[:, 1:4],
        imu_w_body_rps=imu[:, 4:7],
        imu_type=samples.imu_type,
    )


def _window(log: FlightLog, start_s: float, end_s: float | None, max_gap_s: float) -> tuple[float, float]:
    """The replayed window (s, log time), checked against the log's span and for gaps."""
    first, last = log.span_s
    end = last if end_s is None else end_s
    if not (first <= start_s < end <= last):
        raise FlightLogError(
            f"{log.path}: window flight.start_s = {start_s:g} s .. flight.end_s = "
            f"{'end' if end_s is None else f'{end_s:g} s'} is outside the log, which has positions and attitudes "
            f"from {first:.2f} s to {last:.2f} s"
        )
    for name, t in (("positions", log.t_pos_s), ("attitudes", log.t_att_s)):
        inside = (t >= start_s) & (t <= end)
        around = np.flatnonzero(inside)
        lo, hi = max(int(around[0]) - 1, 0) if around.size else 0, (int(around[-1]) + 2) if around.size else len(t)
        _checked_times(log.path, name, t[lo:hi], max_gap_s)
    return start_s, end


def log_imu_samples(
    log: FlightLog, *, start_s: float = 0.0, end_s: float | None = None, max_gap_s: float = 1.0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The log's own IMU over the replayed window [start_s, end_s] (log time, s): sample times on the
    trajectory's clock (0 s at ``start_s``; one sample beyond each end when the log has it), specific
    force (m/s^2) and body rate (rad/s), body axes (M, 3). FlightLogError when the log has no IMU, or
    it does not cover the window, or has gaps longer than ``max_gap_s``."""
    start, end = _window(log, start_s, end_s, max_gap_s)
    t = log.t_imu_s
    if not t.size:
        raise FlightLogError(
            f"{log.path}: imu.source = 'log', but the log has no IMU samples (read: IMU from a DataFlash log; "
            "HIGHRES_IMU or SCALED_IMU from a tlog); use imu.source = 'simulated'"
        )
    if t[0] > start or t[-1] < end:
        raise FlightLogError(
            f"{log.path}: the log's IMU ({log.imu_type}) covers {t[0]:.2f}..{t[-1]:.2f} s, not the whole window "
            f"{start:g}..{end:g} s; choose a window inside it (flight.start_s, flight.end_s)"
        )
    lo = max(int(np.searchsorted(t, start, side="right")) - 1, 0)
    hi = min(int(np.searchsorted(t, end, side="left")) + 1, t.size)
    _checked_times(log.path, log.imu_type, t[lo:hi], max_gap_s)
    return t[lo:hi] - start, log.imu_f_body_mps2[lo:hi], log.imu_w_body_rps[lo:hi]


def _local_ned_rows(lat: FloatArray, lon: FloatArray) -> FloatArray:
    """(K, 3, 3): rows are the local north, east, down unit vectors in ECEF at each point."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    zero = np.zeros_like(lat)
    north = np.stack([-sl * co, -sl * so, cl], axis=-1)
    east = np.stack([-so, co, zero], axis=-1)
    down = -np.stack([cl * co, cl * so, sl], axis=-1)
    return np.stack([north, east, down], axis=1)


def log_trajectory(
    log: FlightLog, truth_rate_hz: float, *, start_s: float = 0.0, end_s: float | None = None, max_gap_s: float = 1.0
) -> Trajectory:
    """The truth trajectory of the log over [start_s, end_s] (log time, s; end None = the log's end),
    sampled at ``truth_rate_hz`` (Hz) from 0 s at ``start_s`` (see the module docstring)."""
    # imported here: scipy's interpolation modules add about a second to every start of the harness
    from scipy.interpolate import CubicSpline, make_smoothing_spline
    from scipy.spatial.transform import Rotation, RotationSpline

    start, end = _window(log, start_s, end_s, max_gap_s)
    n = int(math.floor((end - start) * truth_rate_hz + 1e-9)) + 1
    if n < 2:
        raise FlightLogError(f"{log.path}: window {start:g}..{end:g} s is shorter than one truth step")
    t = start + np.arange(n) / truth_rate_hz
    origin = EnuFrame(float(log.lat_rad[0]), float(log.lon_rad[0]), float(log.alt_m[0]))
    enu = origin.from_geodetic(log.lat_rad, log.lon_rad, log.alt_m)
    if log.raw_fixes:  # GNSS noise would dominate the second derivative: smooth, lambda by GCV
        spline: Any = make_smoothing_spline(log.t_pos_s, enu, axis=0)
    else:
        spline = CubicSpline(log.t_pos_s, enu, axis=0)
    r, v, a = spline(t), spline(t, 1), spline(t, 2)
    lat, lon, h = origin.to_geodetic(r)
    # Earth-fixed ENU of the origin -> local NED at each sample, through ECEF
    ned0 = _local_ned_rows(np.array([origin.lat0_rad]), np.array([origin.lon0_rad]))[0]
    enu0 = np.stack([ned0[1], ned0[0], -ned0[2]])  # rows: east, north, up in ECEF
    to_ned = _local_ned_rows(lat, lon) @ enu0.T
    v_ned = np.einsum("kij,kj->ki", to_ned, v)
    omega_ie_enu = enu0 @ np.array([0.0, 0.0, OMEGA_IE])
    gravity_ned = np.zeros((n, 3))
    gravity_ned[:, 2] = [normal_gravity(float(p), float(q)) for p, q in zip(lat, h, strict=True)]
    f_ned = np.einsum("kij,kj->ki", to_ned, a + 2.0 * np.cross(omega_ie_enu, v)) - gravity_ned
    attitude = RotationSpline(log.t_att_s, Rotation.from_euler("ZYX", log.rpy_rad[:, ::-1]))
    c_nb = attitude(t)
    w_nb_body = attitude(t, 1)
    r_m, r_n = radii(lat)
    w_ie_ned = OMEGA_IE * np.stack([np.cos(lat), np.zeros(n), -np.sin(lat)], axis=-1)
    w_en_ned = np.stack(
        [v_ned[:, 1] / (r_n + h), -v_ned[:, 0] / (r_m + h), -v_ned[:, 1] * np.tan(lat) / (r_n + h)], axis=-1
    )
    yaw, pitch, roll = c_nb.as_euler("ZYX").T
    return Trajectory(
        t_s=t - start,
        lat_rad=lat,
        lon_rad=lon,
        alt_m=h,
        v_ned_mps=v_ned,
        rpy_rad=np.stack([roll, pitch, np.mod(yaw, 2.0 * math.pi)], axis=-1),
        f_body_mps2=c_nb.inv().apply(f_ned),
        w_body_rps=w_nb_body + c_nb.inv().apply(w_ie_ned + w_en_ned),
    )
