"""Constellation geometry: the ED-259 test vector (ECEF, visibility, DOP), YUMA parsing, frames."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from harness.sensors.gnss.almanac import (
    MU_M3_S2,
    Almanac,
    AlmanacEntry,
    constellation,
    dop,
    ecef_to_geodetic,
    enu_rotation,
    geodetic_to_ecef,
    look_angles,
    ned_rotation,
    read_yuma,
    walker_almanac,
)

LAT, LON, H = math.radians(-23.2), math.radians(-45.9), 1000.0
MASK = math.radians(10.0)


@pytest.fixture(scope="module")
def ed259() -> Almanac:
    return constellation("gps-ed259")


def _look(alm: Almanac, tow_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    tow = np.asarray(tow_s, dtype=float)
    rx = np.broadcast_to(geodetic_to_ecef(LAT, LON, H), tow.shape + (3,))
    az, el, _ = look_angles(rx, np.full(tow.shape, LAT), np.full(tow.shape, LON), alm.ecef_m(tow))
    return az, el


def test_prn1_ecef_at_tk0(ed259: Almanac) -> None:
    pos_km = ed259.ecef_m(0.0)[ed259.prns.index(1)] / 1e3
    assert pos_km == pytest.approx([11483.467, 14894.621, -18753.752], abs=1e-3)


def test_visible_set_and_dop_at_sao_jose_dos_campos(ed259: Almanac) -> None:
    az, el = _look(ed259, 0.0)
    visible = el >= MASK
    assert {p for p, v in zip(ed259.prns, visible, strict=True) if v} == {2, 10, 11, 15, 18, 20, 21}
    d = dop(az, el, visible)
    assert float(d.pdop) == pytest.approx(2.139, abs=5e-4)
    assert float(d.hdop) == pytest.approx(1.254, abs=5e-4)
    assert float(d.vdop) == pytest.approx(1.733, abs=5e-4)
    assert float(d.pdop) ** 2 == pytest.approx(float(d.hdop) ** 2 + float(d.vdop) ** 2)


def test_mean_visible_over_a_day_and_the_15_deg_minimum(ed259: Almanac) -> None:
    _, el = _look(ed259, np.arange(0.0, 86400.0, 60.0))
    assert np.mean(np.sum(el >= MASK, axis=1)) == pytest.approx(7.00, abs=5e-3)
    assert np.min(np.sum(el >= math.radians(15.0), axis=1)) == 4


def test_dop_is_nan_with_fewer_than_four_satellites(ed259: Almanac) -> None:
    az, el = _look(ed259, 0.0)
    used = np.zeros(el.shape, dtype=bool)
    used[np.flatnonzero(el >= MASK)[:3]] = True
    assert math.isnan(float(dop(az, el, used).pdop))


def test_yuma_reader_fields_and_errors(ed259: Almanac) -> None:
    assert ed259.prns == tuple(range(1, 25)) and ed259.healthy.all()
    first = ed259.entries[0]
    assert first.sqrt_a_m05 == 5153.620087 and first.week == 1930
    assert first.inclination_rad == pytest.approx(math.radians(55.0), abs=1e-9)
    text = "******** Week 1 almanac for PRN-07 ********\nID: 7\nHealth: 000\nEccentricity: 0.01\n"
    with pytest.raises(ValueError, match="mine.alm.*misses"):
        read_yuma(text, source="mine.alm")
    with pytest.raises(ValueError, match="bad value"):
        read_yuma(text.replace("0.01", "zero"), source="mine.alm")


def test_eccentric_orbit_perigee_apogee_and_period() -> None:
    base = {
        "health": 0,
        "eccentricity": 0.1,
        "toa_s": 0.0,
        "inclination_rad": 0.9,
        "omega_dot_rps": 0.0,
        "sqrt_a_m05": 5153.62,
        "omega0_rad": 0.3,
        "arg_perigee_rad": 0.7,
    }
    alm = Almanac(
        (AlmanacEntry(prn=1, mean_anomaly_rad=0.0, **base), AlmanacEntry(prn=2, mean_anomaly_rad=math.pi, **base))
    )
    a = 5153.62**2
    r = np.linalg.norm(alm.ecef_m(0.0), axis=-1)
    assert r == pytest.approx([a * 0.9, a * 1.1], rel=1e-12)
    period = 2.0 * math.pi * math.sqrt(a**3 / MU_M3_S2)
    quarter = alm.ecef_m(np.array([0.25 * period, 1.25 * period]))
    assert np.linalg.norm(quarter[0], axis=-1) == pytest.approx(np.linalg.norm(quarter[1], axis=-1), rel=1e-9)
    assert quarter[0, 0, 2] == pytest.approx(quarter[1, 0, 2], rel=1e-9)  # Z is unaffected by Earth rotation


def test_dense_constellation_adds_a_second_shell(ed259: Almanac) -> None:
    dense = constellation("gps-ed259+walker24")
    assert len(dense) == 48 and dense.prns[24:] == tuple(range(101, 125))
    az, el = _look(dense, np.arange(0.0, 86400.0, 600.0))
    visible = el >= MASK
    assert np.mean(visible.sum(axis=1)) > 14.0
    assert np.nanmax(dop(az, el, visible).pdop) < 2.0
    with pytest.raises(ValueError, match="nor one of gps-ed259"):
        constellation("beidou")


def test_a_yuma_file_path_names_a_constellation(tmp_path: Path) -> None:
    text = resources.files("harness").joinpath("data/alm_gps_ed259.txt").read_text(encoding="utf-8")
    blocks = text.split("\n\n")
    path = tmp_path / "mine.alm"
    path.write_text("\n\n".join(b for b in blocks if "ID:                          7\n" not in b), encoding="utf-8")
    alm = constellation(str(path))
    assert 7 not in alm.prns and len(alm) == 23


def test_frames_round_trip_and_look_angles() -> None:
    rx = geodetic_to_ecef(LAT, LON, H)
    lat, lon, h = ecef_to_geodetic(rx)
    assert (float(lat), float(lon), float(h)) == pytest.approx((LAT, LON, H), abs=1e-8)
    for rot in (enu_rotation(LAT, LON), ned_rotation(LAT, LON)):
        assert rot @ rot.T == pytest.approx(np.eye(3), abs=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0)
    up = enu_rotation(LAT, LON)[2]
    north = ned_rotation(LAT, LON)[0]
    targets = np.stack([rx + 2e7 * up, rx + 1e5 * north])
    az, el, rng = look_angles(rx, LAT, LON, targets)
    assert el == pytest.approx([math.pi / 2, 0.0], abs=1e-9)
    assert float(az[1]) == pytest.approx(0.0, abs=1e-9) and rng == pytest.approx([2e7, 1e5])


# --- aimed at mutants that survived the tests above (make mutation) -------------------------------


def _dop_reference(az: np.ndarray, el: np.ndarray) -> np.ndarray:
    """(G, P, H, V, T)DOP from the ENU unit vectors to the satellites and a clock column, written out."""
    los = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)
    q = np.linalg.inv(np.hstack([los, np.ones((len(az), 1))]).T @ np.hstack([los, np.ones((len(az), 1))]))
    d = np.diag(q)
    return np.sqrt([d.sum(), d[:3].sum(), d[:2].sum(), d[2], d[3]])


def test_dop_of_exactly_four_and_of_all_satellites_against_the_written_out_formula() -> None:
    az = np.radians([0.0, 90.0, 180.0, 270.0, 45.0])
    el = np.radians([20.0, 35.0, 50.0, 25.0, 80.0])
    four = np.array([True, True, True, True, False])
    d4 = dop(az, el, four)  # four is the least that solves position and clock
    got = [float(d4.gdop), float(d4.pdop), float(d4.hdop), float(d4.vdop), float(d4.tdop)]
    assert got == pytest.approx(_dop_reference(az[:4], el[:4]), rel=1e-12)
    d_all = dop(az, el)  # used=None takes every satellite
    got = [float(d_all.gdop), float(d_all.pdop), float(d_all.hdop), float(d_all.vdop), float(d_all.tdop)]
    assert got == pytest.approx(_dop_reference(az, el), rel=1e-12)


def test_dop_counts_satellites_per_epoch_of_a_batch() -> None:
    az = np.radians(np.tile([0.0, 90.0, 180.0, 270.0, 45.0], (2, 1)))
    el = np.radians(np.tile([20.0, 35.0, 50.0, 25.0, 80.0], (2, 1)))
    used = np.array([[True, True, True, True, False], [True, True, True, False, False]])  # 4 and 3 satellites
    pdop = dop(az, el, used).pdop
    assert pdop.shape == (2,) and math.isfinite(pdop[0]) and math.isnan(pdop[1])
    assert pdop[0] == pytest.approx(_dop_reference(az[0, :4], el[0, :4])[1], rel=1e-12)


def test_yuma_integer_fields_are_ints_and_unknown_labels_are_skipped() -> None:
    text = resources.files("harness").joinpath("data/alm_gps_ed259.txt").read_text(encoding="utf-8")
    extra = text.replace("Health:", "Signal Flags:               0\nHealth:")  # a label this reader does not know
    alm = read_yuma(extra)
    assert alm.prns == tuple(range(1, 25))  # every block, not only up to the first unknown label
    for e in alm.entries:
        assert type(e.prn) is int and type(e.health) is int and type(e.week) is int


def test_walker_constellation_positions_at_toa() -> None:
    """24/3/1 at t = 0 (toa = 0): plane p has node 2 pi p / 3, slot s mean anomaly 2 pi (s / 8 + p / 24),
    all healthy; circular, so the position is r (cos u cos O - sin u cos i sin O, ..., sin u sin i)."""
    inc, sqrt_a = math.radians(56.0), 5440.617
    alm = walker_almanac(24, 3, 1, inc, sqrt_a, first_prn=101, omega0_rad=0.2)
    assert alm.healthy.all() and alm.prns == tuple(range(101, 125))
    r = sqrt_a**2
    expected = []
    for k in range(24):
        plane, slot = divmod(k, 8)
        node = 0.2 + 2.0 * math.pi * plane / 3
        u = 2.0 * math.pi * (slot / 8 + plane / 24)
        expected.append(
            [
                r * (math.cos(u) * math.cos(node) - math.sin(u) * math.cos(inc) * math.sin(node)),
                r * (math.cos(u) * math.sin(node) + math.sin(u) * math.cos(inc) * math.cos(node)),
                r * math.sin(u) * math.sin(inc),
            ]
        )
    np.testing.assert_allclose(alm.ecef_m(0.0), expected, rtol=0, atol=1e-6)


def test_dense_shell_is_the_documented_walker_56_24_3_1() -> None:
    shell = Almanac(constellation("gps-ed259+walker24").entries[24:])
    assert {e.inclination_rad for e in shell.entries} == {math.radians(56.0)}
    assert {e.sqrt_a_m05 for e in shell.entries} == {5440.617}
    # phasing 1: the first satellite of each plane leads the previous plane's by 2 pi * 1 / 24
    firsts = [shell.entries[8 * p].mean_anomaly_rad for p in range(3)]
    assert np.diff(firsts) == pytest.approx([2.0 * math.pi / 24] * 2, abs=1e-15)


def test_frames_are_vectorised() -> None:
    lat = np.array([LAT, 0.3])
    lon = np.array([LON, -1.2])
    ecef = geodetic_to_ecef(lat, lon, np.array([H, 50.0]))
    assert ecef.shape == (2, 3)
    ned = ned_rotation(lat, lon)
    assert ned.shape == (2, 3, 3)
    for i in range(2):
        np.testing.assert_array_equal(ecef[i], geodetic_to_ecef(lat[i], lon[i], [H, 50.0][i]))
        np.testing.assert_array_equal(ned[i], ned_rotation(lat[i], lon[i]))
