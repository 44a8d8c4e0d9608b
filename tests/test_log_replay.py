"""A recorded flight as the truth: a JSBSim flight written as a tlog (and as a DataFlash log) and
replayed reproduces the flight; an ideal IMU synthesised from a replayed log, integrated by the
harness's strapdown, follows it; every bad log named in the issue fails with a clear error before
anything is written."""

from __future__ import annotations

import hashlib
import math
import struct
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from harness.errors import ScenarioError
from harness.flight.jsbsim_flight import Waypoint, fly_waypoints
from harness.flight.log_replay import FlightLogError, log_imu_samples, log_trajectory, read_flight_log
from harness.flight.trajectory import Trajectory
from harness.fusion import FilterConfig, StreamingFilter
from harness.fusion.strapdown import ned_offset
from harness.io.mavlink_out import write_trajectory_tlog
from harness.resources import LOGS_DIR
from harness.scenario import load_scenario
from harness.sensors.imu import recorded_imu, simulate_imu

from .conftest import REPO

DATA = Path(__file__).parent / "data"
FIXTURE = DATA / "jsbsim-sjc-square.tlog"
R_EARTH = 6371000.0
# Round trip of the 10 Hz tlog (1e-7 deg, 1 mm quantisation) through the splines, against the 120 Hz
# JSBSim truth; reached 0.01 m, 0.2 m/s and < 0.01 deg when set.
ROUND_TRIP_POS_M, ROUND_TRIP_VEL_MPS, ROUND_TRIP_ATT_DEG = 0.05, 0.4, 0.05
IDEAL_IMU_60S_M = 1.0  # reached 0.01 m from every start


def _square() -> list[Waypoint]:
    lat, lon = math.radians(-23.2), math.radians(-45.9)
    wps = [Waypoint(lat, lon, 300.0)]
    for course_deg in (0.0, 90.0, 180.0, 270.0):
        c = math.radians(course_deg)
        lat += 1500.0 * math.cos(c) / R_EARTH
        lon += 1500.0 * math.sin(c) / (R_EARTH * math.cos(lat))
        wps.append(Waypoint(lat, lon, 300.0))
    return wps


@pytest.fixture(scope="module")
def flown() -> Trajectory:
    """The JSBSim flight the committed fixture was written from (c172x, 45 m/s, a 1.5 km square)."""
    return fly_waypoints(_square(), 45.0).trajectory


def _differences(a: Trajectory, b: Trajectory, every: int = 12) -> tuple[float, float, float]:
    """Largest position (m), velocity (m/s) and attitude (deg) difference of b against a at b's times."""
    pos, vel, att = 0.0, 0.0, 0.0
    for t in b.t_s[::every]:
        p, q = a.at(float(t)), b.at(float(t))
        pos = max(pos, float(np.linalg.norm(ned_offset(p.lat_rad, p.lon_rad, p.alt_m, q.lat_rad, q.lon_rad, q.alt_m))))
        vel = max(vel, float(np.linalg.norm(p.v_ned_mps - q.v_ned_mps)))
        d = (q.rpy_rad - p.rpy_rad + math.pi) % (2.0 * math.pi) - math.pi
        att = max(att, float(np.degrees(np.abs(d)).max()))
    return pos, vel, att


def test_the_fixture_is_what_the_harness_writes_from_the_flight(flown: Trajectory, tmp_path: Path) -> None:
    """tests/data/jsbsim-sjc-square.tlog regenerates byte for byte (see tests/data/README.md)."""
    again = tmp_path / "again.tlog"
    write_trajectory_tlog(flown, again)
    assert again.read_bytes() == FIXTURE.read_bytes()


def test_tlog_round_trip_reproduces_the_jsbsim_flight(flown: Trajectory) -> None:
    replayed = log_trajectory(read_flight_log(FIXTURE), 120.0)
    assert replayed.duration_s == pytest.approx(flown.duration_s, abs=0.1)
    pos, vel, att = _differences(flown, replayed)
    assert pos < ROUND_TRIP_POS_M and vel < ROUND_TRIP_VEL_MPS and att < ROUND_TRIP_ATT_DEG, (pos, vel, att)


def test_a_window_starts_the_trajectory_at_zero(flown: Trajectory) -> None:
    replayed = log_trajectory(read_flight_log(FIXTURE), 100.0, start_s=20.0, end_s=50.0)
    assert replayed.t_s[0] == 0.0 and replayed.duration_s == pytest.approx(30.0) and replayed.rate_hz() == 100.0
    p, q = flown.at(35.0), replayed.at(15.0)
    assert np.linalg.norm(ned_offset(p.lat_rad, p.lon_rad, p.alt_m, q.lat_rad, q.lon_rad, q.alt_m)) < 0.05


def _ideal_imu_drift(trajectory: Trajectory, starts: Sequence[float]) -> list[float]:
    """INS-only position error (m) 60 s after each start, from an ideal IMU on the trajectory."""
    imu = simulate_imu(trajectory, "ideal", 200.0, seed=0)
    drift = []
    for t0 in starts:
        flt = StreamingFilter(imu, trajectory.at(t0), FilterConfig())
        flt.advance_to(t0 + 60.0)
        est = flt.estimate().pose
        p = trajectory.at(est.t_s)
        error = ned_offset(est.lat_rad, est.lon_rad, est.alt_m, p.lat_rad, p.lon_rad, p.alt_m)
        drift.append(float(np.linalg.norm(error)))
    return drift


def test_an_ideal_imu_from_the_replayed_log_follows_it_for_60_s() -> None:
    """Specific force and body rates are consistent with the splines' motion and the strapdown's
    Earth model (gravity, Earth rate, transport rate), in the turns too."""
    replayed = log_trajectory(read_flight_log(FIXTURE), 120.0)
    drift = _ideal_imu_drift(replayed, (0.0, 30.0, 60.0))
    assert max(drift) < IDEAL_IMU_60S_M, drift


RECORDED_IMU_60S_M = 1.0  # reached 0.61 m from every start at 60 Hz in the log (0.06 m at the truth's 120 Hz)


def test_the_imu_written_into_a_tlog_comes_back_as_the_aircraft_imu(flown: Trajectory, tmp_path: Path) -> None:
    """HIGHRES_IMU at 60 Hz (every second truth sample): read back on the log's clock, in body axes, to
    float32 precision; resampled to 200 Hz and integrated from the flown state it follows the flight."""
    path = tmp_path / "with-imu.tlog"
    write_trajectory_tlog(flown, path, imu_rate_hz=60.0)
    log = read_flight_log(path)
    assert log.imu_type == "HIGHRES_IMU"
    t, f, w = log_imu_samples(log)
    k = np.rint(t * 120.0).astype(int)  # each sample is a truth sample
    assert np.allclose(t, flown.t_s[k], atol=1e-6) and np.all(np.diff(k) == 2)
    assert np.allclose(f, flown.f_body_mps2[k], rtol=1e-6, atol=1e-6)  # float32: 7 digits
    assert np.allclose(w, flown.w_body_rps[k], rtol=1e-6, atol=1e-9)
    imu = recorded_imu(t, f, w, log.span_s[1], "ideal", 200.0)
    assert np.isnan(imu.accel_bias_mps2).all() and imu.rate_hz == 200.0
    for t0 in (0.0, 30.0, 60.0):
        flt = StreamingFilter(imu, flown.at(t0), FilterConfig())
        flt.advance_to(t0 + 60.0)
        est = flt.estimate().pose
        p = flown.at(est.t_s)
        drift = np.linalg.norm(ned_offset(est.lat_rad, est.lon_rad, est.alt_m, p.lat_rad, p.lon_rad, p.alt_m))
        assert drift < RECORDED_IMU_60S_M, (t0, drift)


def test_a_log_without_an_imu_says_so_when_its_imu_is_asked_for() -> None:
    with pytest.raises(FlightLogError, match="no IMU samples.*imu.source = 'simulated'"):
        log_imu_samples(read_flight_log(FIXTURE))


# --- a DataFlash log, written here the way ArduPilot lays one out -----------------------------------

_FMT = struct.Struct("<BB4s16s64s")


def _df_message(kind: int, payload: bytes) -> bytes:
    return b"\xa3\x95" + bytes([kind]) + payload


def _df_format(kind: int, name: str, fmt: str, columns: str, size: int) -> bytes:
    return _df_message(0x80, _FMT.pack(kind, 3 + size, name.encode(), fmt.encode(), columns.encode()))


def write_dataflash(trajectory: Trajectory, path: Path, rate_hz: float = 10.0) -> None:
    """POS (TimeUS, Lat, Lng 1e-7 deg, Alt, RelHomeAlt m) and ATT (TimeUS, Roll, Pitch, Yaw deg) at
    ``rate_hz``, after the FMT messages that define them (and FMT itself)."""
    out = [
        _df_format(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", _FMT.size),
        _df_format(1, "POS", "QLLff", "TimeUS,Lat,Lng,Alt,RelHomeAlt", 24),
        _df_format(2, "ATT", "Qfff", "TimeUS,Roll,Pitch,Yaw", 20),
    ]
    step = round(trajectory.rate_hz() / rate_hz)
    for k in range(0, len(trajectory), step):
        us = 1_000_000 + round(trajectory.t_s[k] * 1e6)
        lat, lon = (round(math.degrees(float(x[k])) * 1e7) for x in (trajectory.lat_rad, trajectory.lon_rad))
        alt = float(trajectory.alt_m[k])
        out.append(_df_message(1, struct.pack("<Qiiff", us, lat, lon, 600.0 + alt, alt)))
        roll, pitch, yaw = np.degrees(trajectory.rpy_rad[k])
        out.append(_df_message(2, struct.pack("<Qfff", us, roll, pitch, yaw)))
    path.write_bytes(b"".join(out))


def test_dataflash_round_trip(flown: Trajectory, tmp_path: Path) -> None:
    path = tmp_path / "flight.bin"
    write_dataflash(flown, path)
    replayed = log_trajectory(read_flight_log(path), 120.0)
    pos, vel, att = _differences(flown, replayed)
    assert pos < ROUND_TRIP_POS_M and vel < ROUND_TRIP_VEL_MPS and att < 2 * ROUND_TRIP_ATT_DEG, (pos, vel, att)


def test_a_truncated_dataflash_log_is_refused(flown: Trajectory, tmp_path: Path) -> None:
    path = tmp_path / "flight.bin"
    write_dataflash(flown, path)
    path.write_bytes(path.read_bytes()[:-7])
    with pytest.raises(FlightLogError, match=r"flight\.bin: truncated: the last message"):
        read_flight_log(path)


# --- bad tlogs ----------------------------------------------------------------------------------------


def _tlog(path: Path, positions: Sequence[float] = (), attitudes: Sequence[float] = ()) -> Path:
    """A tlog of GLOBAL_POSITION_INT and ATTITUDE at the given autopilot times (s), flying north."""
    encoder = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    records = []
    for t in positions:
        message = mavlink.MAVLink_global_position_int_message(
            round(t * 1000), -232000000 + round(t * 40), -459000000, 400000, 300000, 4500, 0, 0, 0
        )
        records.append((t, message))
    records += [(t, mavlink.MAVLink_attitude_message(round(t * 1000), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)) for t in attitudes]
    out = []
    for t, message in sorted(records, key=lambda r: r[0]) if len(set(positions)) == len(positions) else records:
        out.append(round(1.7e15 + t * 1e6).to_bytes(8, "big") + message.pack(encoder))
        encoder.seq = (encoder.seq + 1) % 256
    path.write_bytes(b"".join(out))
    return path


EVERY_TENTH = [0.1 * k for k in range(300)]


def _bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


@pytest.mark.parametrize(
    ("build", "words"),
    [
        (lambda p: _bytes(p, FIXTURE.read_bytes()[:-5]), ["truncated: the last record"]),
        (lambda p: _tlog(p, attitudes=EVERY_TENTH), ["no GLOBAL_POSITION_INT messages", "ATTITUDE (300)"]),
        (lambda p: _tlog(p, positions=EVERY_TENTH), ["no ATTITUDE messages from system 1"]),
        (
            lambda p: _tlog(p, positions=[*EVERY_TENTH[:100], *EVERY_TENTH[50:]], attitudes=EVERY_TENTH),
            ["time goes backwards in GLOBAL_POSITION_INT", "9.900 s then 5.000 s"],
        ),
        (lambda p: _bytes(p, b""), ["empty file"]),
        (lambda p: _bytes(p, b"\x00" * 40), ["is not the start of a MAVLink packet"]),
    ],
    ids=["truncated", "no-position", "no-attitude", "time-backwards", "empty", "garbage"],
)
def test_bad_logs_name_the_file_and_the_problem(build, words: list[str], tmp_path: Path) -> None:  # noqa: ANN001
    path = build(tmp_path / "bad.tlog")
    with pytest.raises(FlightLogError) as info:
        read_flight_log(path)
    assert str(info.value).startswith(str(path))
    for word in words:
        assert word in str(info.value)


def test_gaps_longer_than_the_limit_are_named_with_their_times(tmp_path: Path) -> None:
    times = [t for t in EVERY_TENTH if not 10.0 < t < 13.0]
    log = read_flight_log(_tlog(tmp_path / "gap.tlog", positions=times, attitudes=EVERY_TENTH))
    gap = r"1 gap\(s\) longer than flight.max_gap_s = 1 s in positions: 10\.00\.\.13\.00 s"
    with pytest.raises(FlightLogError, match=gap):
        log_trajectory(log, 100.0)
    assert log_trajectory(log, 100.0, max_gap_s=4.0).duration_s == pytest.approx(29.9)
    assert log_trajectory(log, 100.0, start_s=14.0).duration_s == pytest.approx(15.9)  # a window without it


def test_a_window_outside_the_log_gives_the_log_span(tmp_path: Path) -> None:
    log = read_flight_log(FIXTURE)
    with pytest.raises(FlightLogError, match=r"outside the log, which has positions and attitudes from 0\.00 s"):
        log_trajectory(log, 100.0, start_s=10.0, end_s=10_000.0)
    with pytest.raises(FlightLogError, match="outside the log"):
        log_trajectory(log, 100.0, start_s=5000.0)


# --- scenarios ----------------------------------------------------------------------------------------

REPLAY = f"""
name = "replay-fixture"
seed = 1
[map]
size_px = [{{size}}, {{size}}]
center_deg = [{{lat}}, -45.893]
[flight]
source = "log"
log = "{FIXTURE}"
end_s = 40.0
[camera]
rate_hz = 1.0
[pipelines]
compare = ["canny/ccorr"]
[output]
rerun = false
plots = false
"""


def test_scenario_keys_for_a_log_are_checked(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(REPLAY.format(size=4096, lat=-23.193).replace(f'log = "{FIXTURE}"\n', ""))
    with pytest.raises(ScenarioError, match="source = 'log' needs flight.log"):
        load_scenario(path)
    path.write_text(REPLAY.format(size=4096, lat=-23.193).replace('source = "log"\n', ""))
    with pytest.raises(ScenarioError, match="set source = 'log' to replay it"):
        load_scenario(path)
    path.write_text(REPLAY.format(size=4096, lat=-23.193).replace("end_s = 40.0", "start_s = 50.0\nend_s = 40.0"))
    with pytest.raises(ScenarioError, match="must be after flight.start_s"):
        load_scenario(path)


def _run(tmp_path: Path, text: str) -> subprocess.CompletedProcess[str]:
    path = tmp_path / "replay.toml"
    path.write_text(text)
    return subprocess.run(
        [sys.executable, "-m", "harness", "run", str(path), "--results", str(tmp_path / "runs"), "--quiet"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
    )


def test_a_flight_that_leaves_the_map_fails_before_any_work(tmp_path: Path) -> None:
    """A 1 km tile around a 1.5 km square: exit 2 with where and when it leaves, nothing written."""
    proc = _run(tmp_path, REPLAY.format(size=2048, lat=-23.2))
    assert proc.returncode == 2, proc.stderr
    assert "leaves the imagery at t = " in proc.stderr and "the log is centred on lat -23.19" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "runs").exists()


def test_a_truncated_log_exits_2_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "cut.tlog"
    bad.write_bytes(FIXTURE.read_bytes()[:-5])
    proc = _run(tmp_path, REPLAY.format(size=4096, lat=-23.193).replace(str(FIXTURE), str(bad)))
    assert proc.returncode == 2 and "truncated" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "runs").exists()


def test_a_replayed_scenario_runs_end_to_end(tmp_path: Path) -> None:
    proc = _run(tmp_path, REPLAY.format(size=4096, lat=-23.193))
    assert proc.returncode == 0, proc.stderr
    (folder,) = (tmp_path / "runs").iterdir()
    assert "canny/ccorr" in (folder / "table.md").read_text() and (folder / "telemetry.tlog").is_file()


def test_a_replay_with_the_log_imu_runs_and_a_log_without_one_exits_2(flown: Trajectory, tmp_path: Path) -> None:
    text = REPLAY.format(size=4096, lat=-23.193) + '[imu]\nsource = "log"\n'
    proc = _run(tmp_path, text)
    assert proc.returncode == 2 and "no IMU samples" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "runs").exists()
    with_imu = tmp_path / "with-imu.tlog"
    write_trajectory_tlog(flown, with_imu, imu_rate_hz=60.0)
    proc = _run(tmp_path, text.replace(str(FIXTURE), str(with_imu)))
    assert proc.returncode == 0, proc.stderr
    (folder,) = (tmp_path / "runs").iterdir()
    label = "recorded in the log, resampled to 200 Hz; the filter assumes industrial"
    assert label in (folder / "table.md").read_text()


# --- the committed real flight ------------------------------------------------------------------------

REAL_LOG = LOGS_DIR / "dronekit-log171.bin"
REAL_SHA256 = "a4a3883fa13f28d55878c041cb4cc14deb3e5335aad6b9091f235c9b4e0d95f0"
REAL_IMU_60S_M = 1.0  # reached 0.20 m from every start when set


def test_the_real_log_is_the_recorded_file() -> None:
    assert hashlib.sha256(REAL_LOG.read_bytes()).hexdigest() == REAL_SHA256
    assert REAL_SHA256 in (LOGS_DIR / "SHA256SUMS").read_text() and REAL_SHA256 in (LOGS_DIR / "README.md").read_text()


def test_the_real_log_replays_and_an_ideal_imu_follows_it() -> None:
    """The pre-2016 DataFlash log: 3-D GPS fixes (smoothed) and ATT on TimeMS, from take-off to the
    tumble; the 2.2 s gap at arming (27.3..29.5 s) lies before the window."""
    log = read_flight_log(REAL_LOG)
    assert log.raw_fixes and log.span_s[0] == 0.0 and 205.0 < log.span_s[1] < 212.0
    with pytest.raises(FlightLogError, match=r"27\.34\.\.29\.50 s"):
        log_trajectory(log, 120.0)
    replayed = log_trajectory(log, 120.0, start_s=40.0, end_s=190.0)
    lat, lon = np.degrees(replayed.lat_rad), np.degrees(replayed.lon_rad)
    assert -35.3625 < lat.min() < lat.max() < -35.3615 and 149.1655 < lon.min() < lon.max() < 149.1660
    assert replayed.alt_m.min() > 0.0 and replayed.alt_m.max() < 12.0
    speed = np.linalg.norm(replayed.v_ned_mps[:, :2], axis=1)
    assert 8.0 < speed.max() < 14.0  # up to 12.2 m/s by the log's GPS
    drift = _ideal_imu_drift(replayed, (0.0, 30.0, 60.0, 90.0))
    assert max(drift) < REAL_IMU_60S_M, drift


def test_the_real_log_imu_is_read_on_the_log_clock_in_body_axes() -> None:
    """The log's own IMU (DataFlash IMU, 50 Hz): specific force of magnitude g at rest before take-off,
    along body z (down: negative), and pitch and yaw rates that match the replayed attitude's best at
    zero lag. Measured at rest: 9.58 m/s^2, 0.21 below normal gravity there: within the MPU-6000's
    zero-g tolerance (+-80 mg on z, datasheet), an offset the autopilot's own filter estimates."""
    log = read_flight_log(REAL_LOG)
    assert log.imu_type == "IMU" and np.median(np.diff(log.t_imu_s)) == pytest.approx(0.02, abs=1e-3)
    rest = log.t_imu_s < 20.0  # armed at 27 s
    at_rest = log.imu_f_body_mps2[rest].mean(axis=0)
    assert np.linalg.norm(at_rest) == pytest.approx(9.797, abs=0.080 * 9.80665)
    assert at_rest[2] < -0.99 * np.linalg.norm(at_rest)
    replayed = log_trajectory(log, 120.0, start_s=46.0, end_s=118.0)
    t, _, w = log_imu_samples(log, start_s=46.0, end_s=118.0)

    def correlation(axis: int, lag_s: float) -> float:
        truth = np.interp(t + lag_s, replayed.t_s, replayed.w_body_rps[:, axis])
        return float(np.corrcoef(w[:, axis], truth)[0, 1])

    for axis in (1, 2):  # measured 0.987 and 0.985 at zero lag
        assert correlation(axis, 0.0) > 0.95
        assert correlation(axis, 0.0) > max(correlation(axis, -0.1), correlation(axis, 0.1))


@pytest.mark.slow
def test_the_canonical_replay_scenario_runs() -> None:
    import harness

    result = harness.run("replay-canberra", overrides={"pipelines": {"compare": ["canny"]}, "output": {"rerun": False}})
    navigation = result.navigation
    assert result.scenario.flight.source == "log" and result.mission.flight.trajectory.duration_s == pytest.approx(72.0)
    assert navigation.loc["INS + GNSS", "rms_outage_m"] < navigation.loc["INS only", "rms_outage_m"]
    assert navigation.loc["canny/ncc", "fixes_tried"] > 50
