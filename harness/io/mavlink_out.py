"""Telemetry out: a finished run as MAVLink 2, to a ``.tlog`` file or live over a pymavlink connection.

Systems (one MAVLink system per track, component 1, each with a 1 Hz ``HEARTBEAT`` over its span):

- sysid 1: the truth, and the simulated GNSS receiver (``GPS_RAW_INT``) and its phase changes;
- sysid 2, 3, ...: each navigation run in :attr:`~harness.mission.MissionResult.runs` order (INS only,
  INS + GNSS, then each compared pipeline); :func:`telemetry_systems` gives the table, and sysid 1
  announces it at t = 0 as ``STATUSTEXT`` ("sysid 3: svr-float/ncc").

Messages, per system, times in sim seconds since the scenario start ``t``:

- ``GLOBAL_POSITION_INT``, ``ATTITUDE``, ``LOCAL_POSITION_NED``: the track decimated to ``rate_hz``
  (the first sample of each ``1 / rate_hz`` period; 10 Hz by default). ``time_boot_ms`` = round(1000 t).
  Latitude/longitude in 1e-7 degree, ``alt`` in mm: the harness has no geoid, so "MSL" is the
  height above the WGS-84 ellipsoid, where its flat terrain lies (0 m); ``relative_alt`` is the height
  above that terrain (the same number). Velocities NED, cm/s (clipped to int16), ``hdg`` the true
  heading in centidegrees. ``ATTITUDE``: roll, pitch, yaw (body -> NED, Z-Y-X, yaw in [-pi, pi)) and
  body rates, rad/s: the truth's gyro-frame rates, for an estimate the mean rate between its epochs.
  ``LOCAL_POSITION_NED``: metres in the north-east-down frame parallel to the run's ENU frame at the
  tile centre (:attr:`~harness.mission.MissionResult.enu`), velocity NED m/s.
- ``GPS_RAW_INT`` (sysid 1): each receiver epoch (decimated to ``rate_hz`` if faster). Fix type 3
  with a fix, else 0 (with zero latitude, longitude and altitude); ``satellites_visible`` the tracked
  satellites (0 in an outage); ``eph`` = 100 HDOP, ``epv`` = 100 VDOP (VDOP = sqrt(PDOP^2 - HDOP^2)),
  UINT16_MAX when unknown; ground speed (cm/s) and course (cdeg); ``h_acc`` / ``v_acc`` (mm) and
  ``vel_acc`` (mm/s) from the fix's covariances (square root of the larger horizontal eigenvalue, of
  the down variance). Under spoofing it reports the spoofed fix, as the receiver does.
- ``GPS_INPUT`` (the pipeline's sysid, at the capture time): every visual fix the filter used, as a
  horizontal-only 3-D fix the way companion computers feed an autopilot: ``horiz_accuracy`` (m) is
  the square root of the larger eigenvalue of the fix's covariance; altitude, VDOP, velocities and
  the speed and vertical accuracies are flagged ignored (``ignore_flags``); ``alt`` still carries the
  estimated height the fix was computed at. HDOP is a neutral 1.0 (autopilots gate on it; a visual
  fix has no satellite geometry) and ``satellites_visible`` UINT8_MAX ("unknown").
- ``STATUSTEXT``: the name table (t = 0, sysid 1); GNSS phase changes (outage start and end,
  jamming, spoofing, scintillation; sysid 1); per run, filter resets and reacquisitions
  (``UpdateRecord.reason``) and changes of the spoofing flag, at their state time ``t_apply_s``.
  Texts longer than 50 characters go out in chunks (``id``, ``chunk_seq``).

Timestamps: a tlog record is the 8-byte big-endian microsecond UNIX time followed by the packet, as
pymavlink's ``mavlogfile`` writes; here it is ``epoch + t`` (``TLOG_EPOCH`` = 2026-01-01T00:00:00Z by
default), and ``GPS_RAW_INT.time_usec`` / ``GPS_INPUT.time_usec`` are that time too (GPS week and
milliseconds with ``GPS_MINUS_UTC_S`` leap seconds). Each system numbers its packets from 0.
"""

from __future__ import annotations

import ipaddress
import math
import os
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from harness.errors import HarnessError, OutputError
from harness.flight.trajectory import Trajectory
from harness.geo.frames import EnuFrame
from harness.mission import MissionResult
from harness.navigation import NavRun
from harness.sensors.camera import rotation_body_to_ned
from harness.sensors.gnss.receiver import GnssEpoch

__all__ = [
    "DEFAULT_RATE_HZ",
    "DEFAULT_STREAM_URL",
    "GPS_MINUS_UTC_S",
    "TLOG_EPOCH",
    "TRUTH_SYSID",
    "TelemetryMessage",
    "check_stream_target",
    "stream_telemetry",
    "telemetry_messages",
    "telemetry_systems",
    "write_tlog",
    "write_trajectory_tlog",
]

TLOG_EPOCH = datetime(2026, 1, 1, tzinfo=UTC)
"""The UTC time of sim time 0 in the telemetry."""
DEFAULT_RATE_HZ = 10.0
"""Rate of the position and attitude messages, Hz."""
DEFAULT_STREAM_URL = "udpout:127.0.0.1:14550"
"""A ground station on this machine (QGroundControl and MAVProxy listen on UDP 14550)."""
GPS_MINUS_UTC_S = 18
"""GPS time minus UTC (leap seconds since 2017-01-01), s."""
TRUTH_SYSID = 1
"""System id of the truth and the GNSS receiver; the runs follow from ``TRUTH_SYSID + 1``."""

_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
_UNIX_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
_GPS_EPOCH = datetime(1980, 1, 6, tzinfo=UTC)
_WEEK_MS = 7 * 86400 * 1000
_UINT16_MAX = 65535
_UINT8_MAX = 255
_INT16_MAX = 32767
_TEXT_CHUNK = 50  # characters of one STATUSTEXT
_TICK_EPS = 1e-6  # of a decimation period: sample times a rounding error short of a tick count as on it
_HEARTBEAT_S = 1.0
_BASE_MODE = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
_VISION_IGNORE = (
    mavlink.GPS_INPUT_IGNORE_FLAG_ALT
    | mavlink.GPS_INPUT_IGNORE_FLAG_VDOP
    | mavlink.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ
    | mavlink.GPS_INPUT_IGNORE_FLAG_VEL_VERT
    | mavlink.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
    | mavlink.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY
)
_VISION_HDOP = 1.0
_RESET_REASONS = ("reset", "reacquired")
_GNSS_KINDS = ("gnss", "gnss_vel")
# Network ends a stream cannot use: listening ones (udpin, udp, tcpin) send nothing until a peer writes
# first, and pymavlink's non-blocking TCP writer drops or cuts packets when the socket is busy.
_UNSUITABLE_SCHEMES = ("udpin", "udp", "tcpin", "tcp")


@dataclass(frozen=True)
class TelemetryMessage:
    """One message of the telemetry: sent at sim time ``t_s`` (s) by system ``sysid``."""

    t_s: float
    sysid: int
    message: mavlink.MAVLink_message


def _epoch_us(epoch: datetime) -> int:
    """Microseconds from the UNIX epoch to ``epoch`` (timezone-aware)."""
    if epoch.tzinfo is None:
        raise HarnessError(f"telemetry epoch {epoch.isoformat()} needs a time zone (e.g. UTC)")
    return (epoch - _UNIX_EPOCH) // timedelta(microseconds=1)


def _usec(epoch_us: int, t_s: float) -> int:
    """UNIX time in microseconds of sim time ``t_s`` (s)."""
    return epoch_us + round(t_s * 1e6)


def _deg_e7(rad: float) -> int:
    """An angle in rad as integer 1e-7 degrees."""
    return round(math.degrees(rad) * 1e7)


def _cdeg(rad: float) -> int:
    """An angle as centidegrees in [0, 36000)."""
    return round(math.degrees(rad) % 360.0 * 100.0) % 36000


def _int16(value: float) -> int:
    """``value`` rounded and clipped to +-32767."""
    return max(-_INT16_MAX, min(_INT16_MAX, round(value)))


def _uint16(value: float) -> int:
    """A finite non-negative value in 0..65534, else UINT16_MAX ("unknown")."""
    return min(_UINT16_MAX - 1, round(value)) if math.isfinite(value) and value >= 0.0 else _UINT16_MAX


def _sigma_max(cov: np.ndarray) -> float:
    """Square root of the larger eigenvalue of a 2x2 covariance: the 1-sigma along its worst axis."""
    return math.sqrt(max(float(np.linalg.eigvalsh(np.asarray(cov, dtype=float))[-1]), 0.0))


def _ticks(t_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of the first sample in each ``1 / rate_hz`` period of the times ``t_s`` (s, increasing)."""
    period = np.floor(np.asarray(t_s, dtype=float) * rate_hz + _TICK_EPS)
    return np.flatnonzero(np.r_[True, np.diff(period) > 0])


def _body_rates(t_s: np.ndarray, rpy_rad: np.ndarray) -> np.ndarray:
    """Body rates (K, 3), rad/s, of an attitude history (K,) / (K, 3) body -> NED: the mean rate
    between consecutive epochs (small-angle rotation vector of R_k^T R_k+1 over the step), the first
    epoch taking the first step's."""
    if len(t_s) < 2:
        return np.zeros((len(t_s), 3))
    r = np.array([rotation_body_to_ned(rpy) for rpy in rpy_rad])
    step = np.einsum("kji,kjl->kil", r[:-1], r[1:])
    vee = 0.5 * np.stack([step[:, 2, 1] - step[:, 1, 2], step[:, 0, 2] - step[:, 2, 0], step[:, 1, 0] - step[:, 0, 1]])
    rates = vee.T / np.diff(t_s)[:, None]
    return np.vstack([rates[:1], rates])


def _text(t_s: float, sysid: int, text: str, severity: int, chunk_id: int) -> list[TelemetryMessage]:
    """``text`` (ASCII, others as "?") as STATUSTEXT; longer than 50 characters: chunks with ``chunk_id``
    (a last chunk of exactly 50 is followed by an empty one, which ends the text)."""
    data = text.encode("ascii", errors="replace")
    if len(data) <= _TEXT_CHUNK:
        return [TelemetryMessage(t_s, sysid, mavlink.MAVLink_statustext_message(severity, data))]
    chunks = [data[i : i + _TEXT_CHUNK] for i in range(0, len(data), _TEXT_CHUNK)]
    if len(chunks[-1]) == _TEXT_CHUNK:
        chunks.append(b"")
    return [
        TelemetryMessage(t_s, sysid, mavlink.MAVLink_statustext_message(severity, c, chunk_id, i))
        for i, c in enumerate(chunks)
    ]


class _Texts:
    """STATUSTEXT of one system, numbering its chunked texts."""

    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        self.messages: list[TelemetryMessage] = []
        self._next_id = 1

    def add(self, t_s: float, text: str, severity: int) -> None:
        self.messages += _text(t_s, self.sysid, text, severity, self._next_id)
        if len(text) > _TEXT_CHUNK:
            self._next_id = self._next_id % _UINT16_MAX + 1


def _heartbeats(sysid: int, t0_s: float, t1_s: float) -> list[TelemetryMessage]:
    """A fixed-wing vehicle's HEARTBEAT every second of [t0_s, t1_s] (s)."""
    first, last = math.ceil(t0_s / _HEARTBEAT_S - _TICK_EPS), math.floor(t1_s / _HEARTBEAT_S + _TICK_EPS)
    return [
        TelemetryMessage(
            k * _HEARTBEAT_S,
            sysid,
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_GENERIC, _BASE_MODE, 0, mavlink.MAV_STATE_ACTIVE, 3
            ),
        )
        for k in range(first, last + 1)
    ]


def _track(
    sysid: int,
    t_s: np.ndarray,
    lat_rad: np.ndarray,
    lon_rad: np.ndarray,
    alt_m: np.ndarray,
    v_ned_mps: np.ndarray,
    rpy_rad: np.ndarray,
    rates_rps: np.ndarray,
    enu: EnuFrame,
) -> list[TelemetryMessage]:
    """GLOBAL_POSITION_INT, ATTITUDE and LOCAL_POSITION_NED at each of the samples (K,); geodetic
    position (rad, m above the ellipsoid), NED velocity (K, 3) m/s, roll/pitch/yaw (K, 3) and body
    rates (K, 3), rad and rad/s."""
    local = np.asarray(enu.from_geodetic(lat_rad, lon_rad, alt_m)).reshape(-1, 3)
    out = []
    for k, t in enumerate(t_s):
        ms = round(float(t) * 1000.0)
        alt_mm = round(float(alt_m[k]) * 1000.0)
        vn, ve, vd = (float(v) for v in v_ned_mps[k])
        roll, pitch, yaw = (float(a) for a in rpy_rad[k])
        p, q, r = (float(w) for w in rates_rps[k])
        east, north, up = (float(x) for x in local[k])
        out += [
            TelemetryMessage(
                float(t),
                sysid,
                mavlink.MAVLink_global_position_int_message(
                    ms,
                    _deg_e7(float(lat_rad[k])),
                    _deg_e7(float(lon_rad[k])),
                    alt_mm,
                    alt_mm,
                    _int16(vn * 100.0),
                    _int16(ve * 100.0),
                    _int16(vd * 100.0),
                    _cdeg(yaw),
                ),
            ),
            TelemetryMessage(
                float(t),
                sysid,
                mavlink.MAVLink_attitude_message(ms, roll, pitch, (yaw + math.pi) % (2.0 * math.pi) - math.pi, p, q, r),
            ),
            TelemetryMessage(
                float(t), sysid, mavlink.MAVLink_local_position_ned_message(ms, north, east, -up, vn, ve, vd)
            ),
        ]
    return out


def _gps_raw(epochs: Sequence[GnssEpoch], rate_hz: float, epoch_us: int) -> list[TelemetryMessage]:
    """The receiver's epochs as GPS_RAW_INT on the truth system (see the module docstring)."""
    if not epochs:
        return []
    out = []
    for i in _ticks(np.array([e.t_s for e in epochs]), rate_hz):
        e = epochs[i]
        usec = _usec(epoch_us, e.t_s)
        if e.valid:
            vdop = math.sqrt(max(e.pdop**2 - e.hdop**2, 0.0))
            vn, ve = float(e.v_ned_mps[0]), float(e.v_ned_mps[1])
            alt_mm = round(e.alt_m * 1000.0)
            message = mavlink.MAVLink_gps_raw_int_message(
                usec,
                mavlink.GPS_FIX_TYPE_3D_FIX,
                _deg_e7(e.lat_rad),
                _deg_e7(e.lon_rad),
                alt_mm,
                _uint16(100.0 * e.hdop),
                _uint16(100.0 * vdop),
                _uint16(100.0 * math.hypot(vn, ve)),
                _cdeg(math.atan2(ve, vn)),
                e.n_tracked,
                alt_mm,
                round(1000.0 * _sigma_max(e.cov_ned_m2[0:2, 0:2])),
                round(1000.0 * math.sqrt(float(e.cov_ned_m2[2, 2]))),
                round(1000.0 * _sigma_max(e.cov_vel_ned_m2[0:2, 0:2])),
            )
        else:
            no_fix = (0, 0, 0, _UINT16_MAX, _UINT16_MAX, _UINT16_MAX, _UINT16_MAX)
            message = mavlink.MAVLink_gps_raw_int_message(usec, mavlink.GPS_FIX_TYPE_NO_GPS, *no_fix, e.n_tracked)
        out.append(TelemetryMessage(e.t_s, TRUTH_SYSID, message))
    return out


def _gps_input(run: NavRun, sysid: int, epoch_us: int) -> list[TelemetryMessage]:
    """Each visual fix the filter used as GPS_INPUT at its capture time (see the module docstring)."""
    gps_epoch_us = (_GPS_EPOCH - _UNIX_EPOCH) // timedelta(microseconds=1)
    out = []
    for fix, decision in zip(run.fixes, run.decisions, strict=True):
        if not decision.used:
            continue
        usec = _usec(epoch_us, fix.t_capture_s)
        gps_ms = (usec - gps_epoch_us) // 1000 + GPS_MINUS_UTC_S * 1000
        message = mavlink.MAVLink_gps_input_message(
            usec,
            0,
            _VISION_IGNORE,
            gps_ms % _WEEK_MS,
            gps_ms // _WEEK_MS,
            mavlink.GPS_FIX_TYPE_3D_FIX,
            _deg_e7(fix.lat_rad),
            _deg_e7(fix.lon_rad),
            float(decision.pose_used.alt_m),
            _VISION_HDOP,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            _sigma_max(fix.covariance_m2),
            0.0,
            _UINT8_MAX,
        )
        out.append(TelemetryMessage(fix.t_capture_s, sysid, message))
    return out


def _gnss_phases(epochs: Sequence[GnssEpoch], texts: _Texts) -> None:
    """A STATUSTEXT at the first epoch and at each change of the receiver's phase."""
    previous = None
    for e in epochs:
        if e.phase != previous:
            severity = mavlink.MAV_SEVERITY_NOTICE if e.phase == "nominal" else mavlink.MAV_SEVERITY_WARNING
            texts.add(e.t_s, f"GNSS {e.phase} ({e.n_tracked} tracked)", severity)
            previous = e.phase


def _filter_events(run: NavRun, texts: _Texts) -> None:
    """Filter resets and reacquisitions, and changes of the spoofing flag, at their state times."""
    flagged = False
    for u in sorted(run.solution.updates, key=lambda u: u.t_apply_s):
        if u.reason in _RESET_REASONS:
            texts.add(u.t_apply_s, f"filter {u.reason} on {u.kind} (NIS {u.nis:.3g})", mavlink.MAV_SEVERITY_WARNING)
        if u.kind in _GNSS_KINDS and (u.reason == "spoofing") != flagged:
            flagged = not flagged
            if flagged:
                texts.add(u.t_apply_s, "spoofing monitor flagged GNSS", mavlink.MAV_SEVERITY_WARNING)
            else:
                texts.add(u.t_apply_s, "spoofing monitor cleared GNSS", mavlink.MAV_SEVERITY_NOTICE)


def telemetry_systems(result: MissionResult) -> dict[int, str]:
    """MAVLink system id -> what it carries: ``TRUTH_SYSID`` "truth", then each run's name in order."""
    return {TRUTH_SYSID: "truth"} | {TRUTH_SYSID + 1 + i: run.name for i, run in enumerate(result.runs)}


def telemetry_messages(
    result: MissionResult, *, rate_hz: float = DEFAULT_RATE_HZ, epoch: datetime = TLOG_EPOCH
) -> list[TelemetryMessage]:
    """Every telemetry message of a finished run (see the module docstring), in sending order: by sim
    time, ties in the order heartbeats, texts, tracks, GNSS, visual fixes. ``rate_hz``: rate of the
    track messages (Hz, > 0); ``epoch``: UTC time of sim time 0 (timezone-aware)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise HarnessError(f"telemetry rate must be a positive number of Hz, got {rate_hz}")
    epoch_us = _epoch_us(epoch)
    truth = result.flight.trajectory
    systems = telemetry_systems(result)
    messages = _heartbeats(TRUTH_SYSID, float(truth.t_s[0]), float(truth.t_s[-1]))
    for i, run in enumerate(result.runs):
        t = run.solution.t_s
        messages += _heartbeats(TRUTH_SYSID + 1 + i, float(t[0]), float(t[-1]))
    scenario = result.scenario
    texts = _Texts(TRUTH_SYSID)
    texts.add(0.0, f"scenario {scenario.name} ({scenario.content_hash()})", mavlink.MAV_SEVERITY_INFO)
    for sysid, name in systems.items():
        texts.add(0.0, f"sysid {sysid}: {name}", mavlink.MAV_SEVERITY_INFO)
    _gnss_phases(result.sensors.gnss, texts)
    messages += texts.messages
    for i, run in enumerate(result.runs):
        run_texts = _Texts(TRUTH_SYSID + 1 + i)
        _filter_events(run, run_texts)
        messages += run_texts.messages
    keep = _ticks(truth.t_s, rate_hz)
    messages += _track(
        TRUTH_SYSID,
        truth.t_s[keep],
        truth.lat_rad[keep],
        truth.lon_rad[keep],
        truth.alt_m[keep],
        truth.v_ned_mps[keep],
        truth.rpy_rad[keep],
        truth.w_body_rps[keep],
        result.enu,
    )
    for i, run in enumerate(result.runs):
        s = run.solution
        keep = _ticks(s.t_s, rate_hz)
        rates = _body_rates(s.t_s, s.rpy_rad)
        messages += _track(
            TRUTH_SYSID + 1 + i,
            s.t_s[keep],
            s.lat_rad[keep],
            s.lon_rad[keep],
            s.alt_m[keep],
            s.v_ned_mps[keep],
            s.rpy_rad[keep],
            rates[keep],
            result.enu,
        )
    messages += _gps_raw(result.sensors.gnss, rate_hz, epoch_us)
    for i, run in enumerate(result.runs):
        messages += _gps_input(run, TRUTH_SYSID + 1 + i, epoch_us)
    return sorted(messages, key=lambda m: m.t_s)


def _packets(messages: Iterable[TelemetryMessage]) -> Iterator[tuple[float, bytes]]:
    """(sim time s, MAVLink 2 packet) of each message, each system numbering its packets from 0."""
    encoders: dict[int, mavlink.MAVLink] = {}
    for m in messages:
        encoder = encoders.setdefault(m.sysid, mavlink.MAVLink(None, srcSystem=m.sysid, srcComponent=_COMPID))
        packet = m.message.pack(encoder)
        encoder.seq = (encoder.seq + 1) % 256
        yield m.t_s, packet


def write_tlog(
    result: MissionResult, path: Path, *, rate_hz: float = DEFAULT_RATE_HZ, epoch: datetime = TLOG_EPOCH
) -> int:
    """Write the telemetry of a finished run to the tlog ``path`` (each record: big-endian uint64 UNIX
    microseconds ``epoch + t``, then the MAVLink 2 packet) through a temporary sibling renamed into
    place, so that a failure leaves no file (and an earlier one untouched). Returns the number of
    messages. ``rate_hz``, ``epoch``: as :func:`telemetry_messages`. OutputError when it cannot be written."""
    messages = telemetry_messages(result, rate_hz=rate_hz, epoch=epoch)
    return _write_records(messages, Path(path), _epoch_us(epoch))


def _write_records(messages: list[TelemetryMessage], path: Path, epoch_us: int) -> int:
    """The tlog records of ``messages`` into ``path`` through a temporary sibling; their number."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with tmp.open("wb") as f:
            for t_s, packet in _packets(messages):
                f.write(_usec(epoch_us, t_s).to_bytes(8, "big") + packet)
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return len(messages)


def write_trajectory_tlog(
    trajectory: Trajectory,
    path: Path,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    epoch: datetime = TLOG_EPOCH,
    imu_rate_hz: float | None = None,
) -> int:
    """Write a trajectory alone as a tlog (system ``TRUTH_SYSID``: HEARTBEAT, GLOBAL_POSITION_INT,
    ATTITUDE, LOCAL_POSITION_NED about its first point, as :func:`write_tlog` writes the truth), e.g.
    to replay a JSBSim flight with ``flight.source = "log"``; with ``imu_rate_hz`` also its ideal IMU
    (the trajectory's specific force and body rate) as HIGHRES_IMU at that rate, for
    ``imu.source = "log"``. Returns the number of messages."""
    t = trajectory.t_s
    keep = _ticks(t, rate_hz)
    enu = EnuFrame(float(trajectory.lat_rad[0]), float(trajectory.lon_rad[0]))
    imu = [] if imu_rate_hz is None else _highres_imu(TRUTH_SYSID, trajectory, _ticks(t, imu_rate_hz))
    messages = (
        imu
        + _heartbeats(TRUTH_SYSID, float(t[0]), float(t[-1]))
        + _track(
            TRUTH_SYSID,
            t[keep],
            trajectory.lat_rad[keep],
            trajectory.lon_rad[keep],
            trajectory.alt_m[keep],
            trajectory.v_ned_mps[keep],
            trajectory.rpy_rad[keep],
            trajectory.w_body_rps[keep],
            enu,
        )
    )
    return _write_records(sorted(messages, key=lambda m: m.t_s), Path(path), _epoch_us(epoch))


def _highres_imu(sysid: int, trajectory: Trajectory, keep: np.ndarray) -> list[TelemetryMessage]:
    """HIGHRES_IMU (specific force m/s^2, body rate rad/s, body axes; time since boot) at samples ``keep``."""
    out = []
    for k in keep:
        t = float(trajectory.t_s[k])
        fx, fy, fz = (float(v) for v in trajectory.f_body_mps2[k])
        wx, wy, wz = (float(v) for v in trajectory.w_body_rps[k])
        message = mavlink.MAVLink_highres_imu_message(
            round(t * 1e6), fx, fy, fz, wx, wy, wz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, _HIGHRES_ACCEL_GYRO
        )
        out.append(TelemetryMessage(t, sysid, message))
    return out


_HIGHRES_ACCEL_GYRO = 0b111111  # HIGHRES_IMU.fields_updated: x/y/z acceleration and rotation


def _is_loopback(host: str) -> bool:
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_stream_target(url: str, *, allow_remote: bool = False) -> None:
    """Check a pymavlink connection string for :func:`stream_telemetry`: ``udpout:<host>:<port>`` with a
    loopback host (127.0.0.0/8, ::1, localhost); another host, and any other connection (a serial
    port, ``udpbcast:``), only with ``allow_remote``. ``udpin:``, ``udp:``, ``tcpin:`` (they listen:
    nothing goes out until a peer writes first) and ``tcp:`` (pymavlink's TCP writer drops data when
    the socket is busy) are refused. HarnessError naming the problem."""
    scheme, colon, address = url.partition(":")
    if colon and scheme in _UNSUITABLE_SCHEMES:
        raise HarnessError(
            f"telemetry target {url!r}: a stream sends UDP datagrams, use udpout:<host>:<port> "
            f"(e.g. {DEFAULT_STREAM_URL}, where QGroundControl and MAVProxy listen)"
        )
    if colon and scheme == "udpout":
        host, colon, port = address.rpartition(":")
        if not (colon and host and port.isdigit() and int(port) <= _UINT16_MAX):
            raise HarnessError(f"telemetry target {url!r}: expected udpout:<host>:<port>, e.g. {DEFAULT_STREAM_URL}")
        if not (allow_remote or _is_loopback(host)):
            raise HarnessError(
                f"telemetry target {url!r}: {host} is not a loopback address; sending telemetry to another "
                "machine needs --mavlink-allow-remote (allow_remote=True)"
            )
        return
    if not allow_remote:
        raise HarnessError(
            f"telemetry target {url!r} is not a loopback UDP address (e.g. {DEFAULT_STREAM_URL}); serial "
            "ports, broadcast and other hosts need --mavlink-allow-remote (allow_remote=True)"
        )


def stream_telemetry(
    result: MissionResult,
    url: str = DEFAULT_STREAM_URL,
    *,
    speedup: float = 1.0,
    rate_hz: float = DEFAULT_RATE_HZ,
    epoch: datetime = TLOG_EPOCH,
    allow_remote: bool = False,
) -> int:
    """Send the telemetry of a finished run (the messages of :func:`write_tlog`) over the pymavlink
    connection ``url``, paced by sim time: a message at sim time t leaves ``t / speedup`` seconds after
    the first (1 = real time; 0 = as fast as possible). The target is checked first
    (:func:`check_stream_target`). Returns the number of messages sent; HarnessError for a bad target
    or speed-up, or a connection that cannot be opened."""
    check_stream_target(url, allow_remote=allow_remote)
    if not (math.isfinite(speedup) and speedup >= 0.0):
        raise HarnessError(f"telemetry speed-up must be >= 0 (0: as fast as possible), got {speedup}")
    messages = telemetry_messages(result, rate_hz=rate_hz, epoch=epoch)
    try:
        connection = mavutil.mavlink_connection(url)
    except OSError as exc:
        raise HarnessError(f"telemetry target {url!r}: cannot connect: {exc.strerror or exc}") from None
    try:
        start_wall, start_sim = time.monotonic(), messages[0].t_s if messages else 0.0
        for t_s, packet in _packets(messages):
            if speedup > 0.0:
                delay = start_wall + (t_s - start_sim) / speedup - time.monotonic()
                if delay > 0.0:
                    time.sleep(delay)
            connection.write(packet)
    finally:
        connection.close()
    return len(messages)
