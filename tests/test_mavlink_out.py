"""Telemetry out over MAVLink: the tlog of a short mission read back with pymavlink (systems, messages,
positions within their quantisation, timestamps, the GNSS outage, used visual fixes), mavlogdump,
atomic writing, a loopback UDP stream, and the refusal of remote targets."""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from harness.errors import HarnessError
from harness.io import mavlink_out
from harness.io.mavlink_out import (
    TLOG_EPOCH,
    TRUTH_SYSID,
    check_stream_target,
    stream_telemetry,
    telemetry_systems,
    write_tlog,
)
from harness.mission import MissionResult, run_mission
from harness.scenario import load_scenario

SHORT = """
name = "short-mavlink"
seed = 3
[map]
size_px = [2048, 2048]
[flight]
speed_mps = 45.0
waypoints_deg = [[-23.2022, -45.9000, 300.0], [-23.1978, -45.9000, 300.0]]
[camera]
rate_hz = 2.0
[gnss]
outages = [{ start_s = 4.0, end_s = 8.0 }]
[pipelines]
compare = ["svr-float", "canny/ccorr"]
"""
OUTAGE_S = (4.0, 8.0)
EPOCH_S = TLOG_EPOCH.timestamp()
# Quantisation: lat/lon are rounded to 1e-7 deg and altitude to 1 mm, so a decoded value is within
# half a step; the margin covers the float64 rounding of the degree conversion.
LATLON_TOL_DEG = 0.5e-7 + 1e-12
ALT_TOL_M = 0.5e-3 + 1e-9
TIME_TOL_S = 1e-6  # the tlog's microsecond resolution (and the float64 spacing of ~1.8e9 s: 2.4e-7 s)
TRACK_TYPES = ("HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "LOCAL_POSITION_NED")


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> MissionResult:
    folder = tmp_path_factory.mktemp("mavlink")
    path = folder / "short.toml"
    path.write_text(SHORT)
    return run_mission(load_scenario(path))


def _read(path: Path) -> list:
    log = mavutil.mavlink_connection(str(path))
    messages = []
    while (m := log.recv_msg()) is not None:
        messages.append(m)
    log.close()
    return messages


@pytest.fixture(scope="module")
def tlog(mission: MissionResult, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, list]:
    path = tmp_path_factory.mktemp("tlog") / "telemetry.tlog"
    count = write_tlog(mission, path)
    return path, count, _read(path)


def test_one_system_per_run_with_every_message(mission: MissionResult, tlog) -> None:
    _, count, messages = tlog
    assert len(messages) == count and not [m for m in messages if m.get_type() == "BAD_DATA"]
    systems = telemetry_systems(mission)
    assert systems == {1: "truth"} | {2 + i: run.name for i, run in enumerate(mission.runs)}
    seen = Counter((m.get_type(), m.get_srcSystem()) for m in messages)
    for sysid in systems:
        for kind in TRACK_TYPES:
            assert seen[kind, sysid] > 0, (kind, sysid)
    assert {m.get_srcSystem() for m in messages} == set(systems)
    assert {m.get_srcComponent() for m in messages} == {1}
    assert {s for k, s in seen if k == "GPS_RAW_INT"} == {TRUTH_SYSID}
    # about 1 Hz heartbeats and rate_hz (10) track messages per system over the 10.8 s flight
    duration = mission.flight.trajectory.duration_s
    for sysid in systems:
        assert seen["HEARTBEAT", sysid] == math.floor(duration) + 1
        assert abs(seen["GLOBAL_POSITION_INT", sysid] - 10 * duration) <= 1
    # the name table at t = 0
    texts = [m.text for m in messages if m.get_type() == "STATUSTEXT" and m.get_srcSystem() == TRUTH_SYSID]
    for sysid, name in systems.items():
        assert f"sysid {sysid}: {name}" in texts
    # each system numbers its own packets from 0
    for sysid in systems:
        seq = [m.get_seq() for m in messages if m.get_srcSystem() == sysid]
        assert seq == [i % 256 for i in range(len(seq))]


def test_positions_match_each_runs_solution(mission: MissionResult, tlog) -> None:
    _, _, messages = tlog
    tracks = {TRUTH_SYSID: mission.flight.trajectory} | {2 + i: r.solution for i, r in enumerate(mission.runs)}
    for sysid, track in tracks.items():
        positions = [m for m in messages if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == sysid]
        t = np.array([m.time_boot_ms / 1000.0 for m in positions])
        k = np.abs(track.t_s[None, :] - t[:, None]).argmin(axis=1)
        assert np.all(np.abs(track.t_s[k] - t) <= 0.5e-3)
        lat = np.array([m.lat for m in positions]) * 1e-7
        lon = np.array([m.lon for m in positions]) * 1e-7
        alt = np.array([m.alt for m in positions]) * 1e-3
        assert np.all(np.abs(lat - np.degrees(track.lat_rad[k])) <= LATLON_TOL_DEG), sysid
        assert np.all(np.abs(lon - np.degrees(track.lon_rad[k])) <= LATLON_TOL_DEG), sysid
        assert np.all(np.abs(alt - track.alt_m[k]) <= ALT_TOL_M), sysid
        # the local NED position is the same point in the tile's ENU frame (float32 on the wire)
        local = [m for m in messages if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() == sysid]
        enu = mission.enu.from_geodetic(track.lat_rad[k], track.lon_rad[k], track.alt_m[k])
        ned = np.array([[m.x, m.y, m.z] for m in local])
        np.testing.assert_allclose(ned, enu[:, [1, 0, 2]] * [1, 1, -1], atol=1e-3)


def test_timestamps_are_sim_time_from_the_epoch(tlog) -> None:
    _, _, messages = tlog
    stamps = np.array([m._timestamp for m in messages])
    assert np.all(np.diff(stamps) >= 0.0)
    assert stamps[0] == pytest.approx(EPOCH_S, abs=TIME_TOL_S)
    for m in messages:
        if hasattr(m, "time_boot_ms"):
            assert abs(m._timestamp - EPOCH_S - m.time_boot_ms / 1000.0) <= 0.5e-3 + TIME_TOL_S
        if hasattr(m, "time_usec"):
            assert abs(m._timestamp - m.time_usec * 1e-6) <= TIME_TOL_S


def test_gps_raw_int_follows_the_receiver_through_the_outage(mission: MissionResult, tlog) -> None:
    _, _, messages = tlog
    raw = [m for m in messages if m.get_type() == "GPS_RAW_INT"]
    assert len(raw) == len(mission.sensors.gnss)
    for m, epoch in zip(raw, mission.sensors.gnss, strict=True):
        t = m._timestamp - EPOCH_S
        assert t == pytest.approx(epoch.t_s, abs=TIME_TOL_S)
        if OUTAGE_S[0] <= t < OUTAGE_S[1]:
            assert (m.fix_type, m.satellites_visible, m.lat, m.lon, m.eph) == (0, 0, 0, 0, 65535)
        else:
            assert m.fix_type == 3 and m.satellites_visible == epoch.n_tracked > 0
            assert m.eph == round(100 * epoch.hdop) and 0 < m.epv < 65535
            assert abs(m.lat * 1e-7 - np.degrees(epoch.lat_rad)) <= LATLON_TOL_DEG
    texts = [(m._timestamp - EPOCH_S, m.text) for m in messages if m.get_type() == "STATUSTEXT"]
    starts = [t for t, text in texts if text.startswith("GNSS outage")]
    ends = [t for t, text in texts if text.startswith("GNSS nominal") and t > 0]
    assert len(starts) == len(ends) == 1
    assert OUTAGE_S[0] <= starts[0] < OUTAGE_S[0] + 0.5 and OUTAGE_S[1] <= ends[0] < OUTAGE_S[1] + 0.5


def test_gps_input_carries_each_used_fix(mission: MissionResult, tlog) -> None:
    _, _, messages = tlog
    assert mission.vision_runs
    for i, run in enumerate(mission.runs):
        sysid = 2 + i
        sent = [m for m in messages if m.get_type() == "GPS_INPUT" and m.get_srcSystem() == sysid]
        used = [f for f, d in zip(run.fixes, run.decisions, strict=True) if d.used]
        assert len(sent) == len(used), run.name
        for m, fix in zip(sent, used, strict=True):
            assert m._timestamp - EPOCH_S == pytest.approx(fix.t_capture_s, abs=TIME_TOL_S)
            assert abs(m.lat * 1e-7 - np.degrees(fix.lat_rad)) <= LATLON_TOL_DEG
            sigma = math.sqrt(np.linalg.eigvalsh(fix.covariance_m2)[-1])
            assert m.horiz_accuracy == pytest.approx(sigma, rel=1e-6)  # float32 on the wire
            assert m.fix_type == 3 and not m.ignore_flags & 64  # horizontal accuracy is used
            assert m.ignore_flags & (1 | 8 | 16) == 1 | 8 | 16  # altitude and velocities are not
    # the reacquisitions of the filter are reported by their run's system
    for i, run in enumerate(mission.runs):
        events = [u for u in run.solution.updates if u.reason in ("reset", "reacquired")]
        texts = [m for m in messages if m.get_type() == "STATUSTEXT" and m.get_srcSystem() == 2 + i]
        assert len([m for m in texts if m.text.startswith("filter ")]) == len(events), run.name


def test_mavlogdump_lists_the_log(tlog) -> None:
    path, count, _ = tlog
    tool = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run([sys.executable, str(tool), str(path)], capture_output=True, text=True, check=True)
    lines = out.stdout.splitlines()
    assert len(lines) == count and not [line for line in lines if "BAD_DATA" in line]
    assert lines[0].startswith("2026-01-01") and "HEARTBEAT" in lines[0]


def test_a_failed_write_leaves_no_file(mission: MissionResult, tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "telemetry.tlog"
    path.write_bytes(b"earlier")

    def broken(messages):
        yield 0.0, b"\xfd"
        raise RuntimeError("encoder failed")

    monkeypatch.setattr(mavlink_out, "_packets", broken)
    with pytest.raises(RuntimeError, match="encoder failed"):
        write_tlog(mission, path)
    assert path.read_bytes() == b"earlier" and [p.name for p in tmp_path.iterdir()] == ["telemetry.tlog"]


def test_long_texts_go_out_in_chunks() -> None:
    text = "x" * 120
    chunks = mavlink_out._text(1.0, 2, text, 6, 7)
    assert [c.message.chunk_seq for c in chunks] == [0, 1, 2] and {c.message.id for c in chunks} == {7}
    assert "".join(c.message.text for c in chunks) == text
    assert [len(c.message.text) for c in mavlink_out._text(1.0, 2, "y" * 100, 6, 1)] == [50, 50, 0]
    assert mavlink_out._text(1.0, 2, "short", 6, 1)[0].message.id == 0


def _tlog_packets(path: Path) -> tuple[list[float], list[bytes]]:
    """(sim time s, MAVLink 2 packet) of each record of an unsigned tlog."""
    data = path.read_bytes()
    times, packets, i = [], [], 0
    while i < len(data):
        times.append(int.from_bytes(data[i : i + 8], "big") * 1e-6 - EPOCH_S)
        assert data[i + 8] == 0xFD  # MAVLink 2
        size = 12 + data[i + 9]  # header 10, payload, checksum 2
        packets.append(data[i + 8 : i + 8 + size])
        i += 8 + size
    return times, packets


class _Recorder:
    """A pymavlink connection that keeps what is written to it and when (time.monotonic, s)."""

    def __init__(self) -> None:
        self.packets: list[bytes] = []
        self.wall_s: list[float] = []
        self.closed = False

    def write(self, packet: bytes) -> None:
        self.packets.append(packet)
        self.wall_s.append(time.monotonic())

    def close(self) -> None:
        self.closed = True


def test_stream_sends_the_tlog_paced_by_sim_time(mission: MissionResult, tlog, monkeypatch) -> None:
    recorder = _Recorder()
    monkeypatch.setattr(mavutil, "mavlink_connection", lambda url: recorder)
    speedup = 50.0
    start = time.monotonic()
    sent = stream_telemetry(mission, "udpout:127.0.0.1:14550", speedup=speedup)
    times, packets = _tlog_packets(tlog[0])
    assert sent == len(packets) and recorder.packets == packets and recorder.closed
    # no packet leaves before its sim time / speed-up; the paced stream takes the flight / speed-up
    due = start + (np.array(times) - times[0]) / speedup
    assert np.all(np.array(recorder.wall_s) >= due - 1e-3)
    assert recorder.wall_s[-1] - start >= mission.flight.trajectory.duration_s / speedup - 1e-3


def _drain(listener, received: list) -> None:
    """Collect messages until none came for 0.5 s."""
    while (m := listener.recv_match(blocking=True, timeout=0.5)) is not None:
        received.append(m)


def test_stream_over_loopback_udp(mission: MissionResult) -> None:
    listener = mavutil.mavlink_connection("udpin:127.0.0.1:0")  # port 0: a free one
    port = listener.port.getsockname()[1]
    received: list = []
    reader = threading.Thread(target=_drain, args=(listener, received))  # an unread socket overflows
    reader.start()
    try:
        # paced at 100x (the flight in under 2 s): as fast as possible, the Python reader of a loaded 2-core
        # machine missed every HEARTBEAT or GLOBAL_POSITION_INT of one system (make test, session 8)
        sent = stream_telemetry(mission, f"udpout:127.0.0.1:{port}", speedup=100.0)
    finally:
        reader.join()
        listener.close()
    kinds = Counter((m.get_type(), m.get_srcSystem()) for m in received)
    for sysid in telemetry_systems(mission):
        assert kinds["HEARTBEAT", sysid] > 0 and kinds["GLOBAL_POSITION_INT", sysid] > 0
    # UDP may still drop datagrams under load, never garble them
    assert 0 < len(received) <= sent and "BAD_DATA" not in {k for k, _ in kinds}


@pytest.mark.parametrize(
    "url", ["udpout:10.1.2.3:14550", "udpout:example.com:14550", "udpout:0.0.0.0:14550", "/dev/ttyUSB0", "udpbcast:x:1"]
)
def test_remote_targets_need_allow_remote(mission: MissionResult, url: str) -> None:
    with pytest.raises(HarnessError, match="allow_remote"):
        stream_telemetry(mission, url, speedup=0)
    check_stream_target(url, allow_remote=True)


@pytest.mark.parametrize(
    "url", ["udpin:127.0.0.1:14550", "udp:127.0.0.1:14550", "tcp:127.0.0.1:5760", "udpout:127.0.0.1", "udpout:x:y"]
)
def test_listening_tcp_or_malformed_targets_are_refused(url: str) -> None:
    with pytest.raises(HarnessError, match="udpout:<host>:<port>"):
        check_stream_target(url, allow_remote=True)


@pytest.mark.parametrize("url", ["udpout:127.0.0.1:14550", "udpout:localhost:14550", "udpout:127.0.0.2:5760"])
def test_loopback_targets_pass(url: str) -> None:
    check_stream_target(url)


def test_bad_speedup_and_rate_are_refused(mission: MissionResult, tmp_path: Path) -> None:
    with pytest.raises(HarnessError, match="speed-up"):
        stream_telemetry(mission, speedup=-1.0)
    with pytest.raises(HarnessError, match="rate"):
        write_tlog(mission, tmp_path / "telemetry.tlog", rate_hz=0.0)
    assert not list(tmp_path.iterdir())
