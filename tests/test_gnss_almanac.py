"""Almanac orbits against a real NAVCEN YUMA almanac and an independent IS-GPS-200 reference.

The package almanac (ED-259) has toa = 0, circular orbits and one node rate, so it leaves the
``- OMEGA_E * toa`` node term, the eccentric-anomaly path and the node-rate term untested. The
almanac here is a real published week (tests/data/README.md: source, licence, SHA-256): toa =
405504 s, eccentricities 2.7e-4 .. 2.5e-2 and per-satellite node rates.

Three kinds of checks:

* the harness against a second implementation written here from IS-GPS-200 Table 20-IV (scalar
  ``math``, fixed-point Kepler iteration, half-angle true anomaly: none of it shared with the
  harness's vectorised Newton/atan2 code), at epochs at, near and far from toa and across the
  end of the GPS week;
* the orbit plane in the inertial frame of the week start: its node must be
  ``Omega0 + Omega_dot * (t - toa)`` and its tilt the inclination (geometry, no ECEF formula);
* epoch-shift invariance: describing the same orbit from another toa (mean anomaly and node
  carried along) must not move a satellite.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from harness.sensors.gnss.almanac import MU_M3_S2, OMEGA_E_RPS, Almanac, AlmanacEntry, load_yuma

ALMANAC = Path(__file__).parent / "data" / "almanac.yuma.week0149.405504.txt"
ALMANAC_SHA256 = "f7d6880e58ab006ef7cc36a7a1f4e887c65348c61fd3df00e73dfda7a568eba9"
TOA_S = 405504.0
WEEK_S = 604800.0

# IS-GPS-200 constants, typed here from the standard (not imported from the harness).
MU = 3.986005e14  # WGS-84 gravitational constant for GPS, m^3/s^2
OMEGA_E = 7.2921151467e-5  # WGS-84 Earth rotation rate, rad/s

# Tolerance of harness-vs-reference position agreement. Both are double-precision evaluations of
# the same closed-form equations; the largest angles involved are ~60 rad (n*tk, OMEGA_E*(tk+toa))
# whose rounding (~1e-14 rad) times the orbit radius (2.7e7 m) is ~3e-7 m, and Kepler's equation is
# solved to 1e-12 rad (2.7e-5 m, far less in practice). 1 mm is >100x those bounds yet 1e5x below
# the smallest error of either known regression (sign of OMEGA_E*toa: ~5e7 m; Omega_dot dropped:
# >1e2 m one hour from toa, 6.4e4 m half a week away).
POS_TOL_M = 1e-3

# Epochs (GPS seconds of week, or beyond the week end for the crossover cases) and what they probe.
EPOCHS_S = {
    "at toa": TOA_S,
    "toa + 1 h": TOA_S + 3600.0,
    "toa - 1 day": TOA_S - 86400.0,
    "week start (tk = -toa, wrapped to the next week)": 0.0,
    "toa - 3.5 days + 1 s (tk near -half week)": TOA_S - 302399.0,
    "week end - 1 s": WEEK_S - 1.0,
    "next week, tow 1000 s": WEEK_S + 1000.0,
}


@pytest.fixture(scope="module")
def navcen() -> Almanac:
    return load_yuma(ALMANAC)


# --- the independent reference (IS-GPS-200 Table 20-IV with the almanac simplifications) ---------


def _eccentric_anomaly(mean_anomaly: float, e: float) -> float:
    """Kepler's equation M = E - e sin E by fixed-point iteration, to 1e-12 rad."""
    ecc = mean_anomaly
    for _ in range(200):
        nxt = mean_anomaly + e * math.sin(ecc)
        if abs(nxt - ecc) < 1e-12:
            return nxt
        ecc = nxt
    raise AssertionError("Kepler iteration did not converge")


def reference_ecef(sat: AlmanacEntry, t_s: float) -> tuple[float, float, float]:
    """ECEF position (m) of an almanac satellite at GPS time ``t_s`` (s from the almanac week start).

    Almanac case of IS-GPS-200 Table 20-IV: no mean-motion correction, harmonic corrections or
    inclination rate; YUMA gives the inclination itself (not the offset from 0.3 semicircles).
    """
    a = sat.sqrt_a_m05 * sat.sqrt_a_m05  # semi-major axis
    n0 = math.sqrt(MU / (a * a * a))  # computed mean motion
    tk = t_s - sat.toa_s  # time from the almanac reference epoch, with the end-of-week crossover:
    if tk > WEEK_S / 2:
        tk -= WEEK_S
    elif tk < -WEEK_S / 2:
        tk += WEEK_S
    mk = sat.mean_anomaly_rad + n0 * tk
    e = sat.eccentricity
    ek = _eccentric_anomaly(mk, e)
    nu = 2.0 * math.atan2(math.sqrt(1.0 + e) * math.sin(ek / 2.0), math.sqrt(1.0 - e) * math.cos(ek / 2.0))
    phi = nu + sat.arg_perigee_rad  # argument of latitude
    r = a * (1.0 - e * math.cos(ek))  # radius
    xp, yp = r * math.cos(phi), r * math.sin(phi)  # position in the orbital plane
    node = sat.omega0_rad + (sat.omega_dot_rps - OMEGA_E) * tk - OMEGA_E * sat.toa_s  # corrected node longitude
    ci, si = math.cos(sat.inclination_rad), math.sin(sat.inclination_rad)
    cn, sn = math.cos(node), math.sin(node)
    return (xp * cn - yp * ci * sn, xp * sn + yp * ci * cn, yp * si)


def _reference(alm: Almanac, t_s: float) -> np.ndarray:
    return np.array([reference_ecef(sat, t_s) for sat in alm.entries])


def _to_week_start_inertial(ecef_m: np.ndarray, t_s: float) -> np.ndarray:
    """Rotate ECEF vectors (..., 3) at week time ``t_s`` into the ECEF axes of the week start."""
    c, s = math.cos(OMEGA_E * t_s), math.sin(OMEGA_E * t_s)
    x, y, z = ecef_m[..., 0], ecef_m[..., 1], ecef_m[..., 2]
    return np.stack([c * x - s * y, s * x + c * y, z], axis=-1)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


# --- the data and its parsing ---------------------------------------------------------------


def test_almanac_file_is_the_recorded_navcen_publication() -> None:
    assert hashlib.sha256(ALMANAC.read_bytes()).hexdigest() == ALMANAC_SHA256


def test_reader_takes_a_navcen_almanac_with_its_right_ascen_at_week_label(navcen: Almanac) -> None:
    assert "Right Ascen at Week(rad)" in ALMANAC.read_text(encoding="utf-8")
    assert navcen.prns == tuple(p for p in range(1, 33) if p != 28)
    assert navcen.healthy.tolist() == [p != 11 for p in navcen.prns]  # PRN 11: health 063
    assert {e.toa_s for e in navcen.entries} == {TOA_S} and {e.week for e in navcen.entries} == {149}
    # PRN 1, typed from the file
    assert dataclasses.astuple(navcen.entries[0]) == (
        1,
        0,
        0.1139211655e-001,
        405504.0,
        0.9867355387,
        -0.7886042771e-008,
        5153.623047,
        -0.1912602899e001,
        0.881498914,
        -0.2769097477e001,
        0.4291534424e-003,
        -0.1091393642e-010,
        149,
    )
    ecc = np.array([e.eccentricity for e in navcen.entries])
    assert ecc.min() > 2e-4 and ecc.max() < 3e-2 and ecc.max() > 2e-2  # the eccentric path is exercised


def test_reference_uses_the_same_constants_as_the_harness() -> None:
    assert (MU_M3_S2, OMEGA_E_RPS) == (MU, OMEGA_E)


# --- harness vs the independent reference ---------------------------------------------------


@pytest.mark.parametrize("t_s", list(EPOCHS_S.values()), ids=list(EPOCHS_S))
def test_ecef_matches_the_independent_is_gps_200_reference(navcen: Almanac, t_s: float) -> None:
    tow = t_s % WEEK_S  # the harness takes a time of week
    err = np.linalg.norm(navcen.ecef_m(tow) - _reference(navcen, t_s), axis=-1)
    worst = int(np.argmax(err))
    assert err[worst] < POS_TOL_M, f"PRN {navcen.prns[worst]} at t = {t_s} s off by {err[worst]:.3f} m"


def test_ecef_is_vectorised_over_epochs_like_single_calls(navcen: Almanac) -> None:
    times = np.array([[0.0, 1000.0], [TOA_S, WEEK_S - 1.0]])
    batch = navcen.ecef_m(times)
    assert batch.shape == (2, 2, len(navcen), 3)
    for idx in np.ndindex(times.shape):
        np.testing.assert_allclose(batch[idx], _reference(navcen, float(times[idx])), rtol=0, atol=POS_TOL_M)


def test_positions_are_continuous_across_the_end_of_the_gps_week(navcen: Almanac) -> None:
    before, after = navcen.ecef_m(WEEK_S - 0.5), navcen.ecef_m(0.5)  # 1 s apart, across the rollover
    step = np.linalg.norm(after - before, axis=-1)
    expected = np.linalg.norm(_reference(navcen, WEEK_S + 0.5) - _reference(navcen, WEEK_S - 0.5), axis=-1)
    np.testing.assert_allclose(step, expected, rtol=0, atol=POS_TOL_M)
    assert np.all((step > 1.0e3) & (step < 5.0e3))  # ECEF speed of a GPS satellite, ~1.4 .. 3.9 km/s


def test_radius_spans_perigee_to_apogee_of_the_eccentric_orbits(navcen: Almanac) -> None:
    times = np.arange(0.0, 43200.0, 600.0)  # half a sidereal day: one full orbit
    r = np.linalg.norm(navcen.ecef_m(times), axis=-1)
    a = np.array([e.sqrt_a_m05 for e in navcen.entries]) ** 2
    e = np.array([e.eccentricity for e in navcen.entries])
    assert np.all(r.min(axis=0) >= a * (1 - e) - 1e-3) and np.all(r.max(axis=0) <= a * (1 + e) + 1e-3)
    # sampled every 600 s, the extremes come within ~0.1 % of a*e of perigee and apogee
    np.testing.assert_allclose(r.max(axis=0) - r.min(axis=0), 2 * a * e, rtol=2e-2)


# --- geometry in the inertial frame and epoch-shift invariance ---------------------------------


@pytest.mark.parametrize("t_s", [TOA_S, TOA_S + 3600.0, TOA_S - 86400.0, TOA_S - 302399.0, 1000.0 + WEEK_S])
def test_orbit_plane_node_and_inclination_in_the_week_start_frame(navcen: Almanac, t_s: float) -> None:
    """In the (non-rotating) ECEF axes of the week start the node is Omega0 + Omega_dot * (t - toa).

    Two satellites that differ only in mean anomaly share the orbit plane at any instant, so the
    cross product of their positions is the plane normal (sin i sin O, -sin i cos O, cos i) exactly.
    """
    shifted = Almanac(tuple(dataclasses.replace(e, mean_anomaly_rad=e.mean_anomaly_rad + 1.0) for e in navcen.entries))
    tow = t_s % WEEK_S
    p = _to_week_start_inertial(navcen.ecef_m(tow), t_s)
    q = _to_week_start_inertial(shifted.ecef_m(tow), t_s)
    h = np.cross(p, q)
    node = np.arctan2(h[:, 0], -h[:, 1])
    inclination = np.arctan2(np.hypot(h[:, 0], h[:, 1]), h[:, 2])
    tk = t_s - TOA_S
    tk -= WEEK_S * round(tk / WEEK_S)
    expected = np.array([e.omega0_rad + e.omega_dot_rps * tk for e in navcen.entries])
    # 1e-9 rad (2.7 cm at GPS radius) bounds the rounding of the ~60 rad phases; Omega_dot * tk
    # is 2.9e-5 rad one hour from toa, and the toa sign error moves the node by 2 OMEGA_E toa.
    np.testing.assert_allclose(_wrap(node - expected), 0.0, atol=1e-9)
    np.testing.assert_allclose(inclination, [e.inclination_rad for e in navcen.entries], rtol=0, atol=1e-12)


@pytest.mark.parametrize("shift_s", [86400.0, -200000.0])
def test_moving_toa_with_consistent_elements_leaves_positions_unchanged(navcen: Almanac, shift_s: float) -> None:
    """The same orbit described from another reference epoch toa' = toa + d: M0' = M0 + n d and
    Omega0' = Omega0 + Omega_dot d (the inertial node at toa' counted from the week-start meridian).

    Earth rotation enters only through OMEGA_E * (tk + toa) = OMEGA_E * t, which does not depend on
    the epoch chosen, so the positions must not move. A flipped sign of the OMEGA_E * toa term moves
    them by 2 OMEGA_E d of node, a dropped Omega_dot by Omega_dot d (17 km for d = 1 day).
    """

    def moved(e: AlmanacEntry) -> AlmanacEntry:
        n = math.sqrt(MU / e.sqrt_a_m05**6)
        return dataclasses.replace(
            e,
            toa_s=e.toa_s + shift_s,
            mean_anomaly_rad=e.mean_anomaly_rad + n * shift_s,
            omega0_rad=e.omega0_rad + e.omega_dot_rps * shift_s,
        )

    other = Almanac(tuple(moved(e) for e in navcen.entries))
    for t_s in (TOA_S + shift_s / 2, TOA_S + shift_s / 2 + 3600.0):  # tk within half a week of both toa
        np.testing.assert_allclose(other.ecef_m(t_s), navcen.ecef_m(t_s), rtol=0, atol=POS_TOL_M)


def test_kepler_solution_holds_up_to_the_documented_eccentricity(navcen: Almanac) -> None:
    """The 12 Newton steps are documented as exact for e < 0.1; at e = 0.0999 the harness must still
    agree with the reference's fixed-point iteration (solved to 1e-12 rad) within POS_TOL_M over a whole
    orbit. A scheme contracting by about 2 e per step instead of Newton's quadratic convergence is left
    up to 0.2^12 * e rad (3 to 6 mm at GPS radius) off there."""
    alm = Almanac(tuple(dataclasses.replace(e, eccentricity=0.0999) for e in navcen.entries))
    times = TOA_S + np.arange(0.0, 43200.0, 300.0)  # half a sidereal day: every mean anomaly
    err = np.linalg.norm(alm.ecef_m(times) - np.stack([_reference(alm, float(t)) for t in times]), axis=-1)
    assert err.max() < POS_TOL_M
