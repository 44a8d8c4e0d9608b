"""Integrity of visual fixes: solution separation, fix-to-fix corroboration, the attitude offset of a perfect
fix, protection levels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from harness.fusion.ekf import NavSolution
from harness.geo.frames import EnuFrame
from harness.navigation import HOVER_SPEED_MPS, matcher_correlation_s, vision_free_separation
from harness.sensors.camera import rotation_body_to_ned
from harness.vision.integrity import (
    CHI2_2_99,
    HPL_99_FACTOR,
    SEPARATION_PROBABILITY,
    CorroborationConfig,
    FixCorroborator,
    SolutionSeparation,
    attitude_offset_ne_m,
    protection_levels_m,
)

R = np.eye(2) * 4.0  # (2 m)^2 fix covariance
V = np.array([30.0, 40.0])  # north, east m/s
P_V = np.eye(2) * 0.01


def test_constants_are_the_chi_square_quantiles() -> None:
    assert pytest.approx(chi2.ppf(0.99, 2)) == CHI2_2_99
    assert pytest.approx(3.0349, abs=1e-4) == HPL_99_FACTOR


def test_first_fix_is_uncorroborated_then_a_consistent_one_is_corroborated() -> None:
    c = FixCorroborator(CorroborationConfig(accel_sigma_mps2=0.0))
    ok, why = c.check(0.0, np.zeros(2), R, V, P_V)
    assert not ok and why.startswith("uncorroborated")
    # 0.5 s later, exactly where the inertial motion puts it
    ok, why = c.check(0.5, V * 0.5, R, V, P_V)
    assert ok and why == ""


def test_a_fix_off_the_inertial_motion_is_rejected_at_the_chi_square_gate() -> None:
    """The gate is on d^T S^-1 d with S = R1 + R2 + P_v dt^2: a displacement error just inside and just
    outside sqrt(9.21 * S) along one axis is accepted and rejected."""
    dt = 0.5
    s = 2 * 4.0 + 0.01 * dt * dt
    limit = math.sqrt(CHI2_2_99 * s)
    for offset, expected in ((0.99 * limit, True), (1.01 * limit, False)):
        c = FixCorroborator(CorroborationConfig(accel_sigma_mps2=0.0))
        c.check(0.0, np.zeros(2), R, V, P_V)
        ok, why = c.check(dt, V * dt + np.array([offset, 0.0]), R, V, P_V)
        assert ok is expected, (offset, why)
        if not expected:
            assert why.startswith("inconsistent")


def test_a_wrong_fix_does_not_block_the_next_good_one() -> None:
    """A good fix is corroborated by an earlier good one even when a wrong one came in between."""
    c = FixCorroborator(CorroborationConfig(accel_sigma_mps2=0.0))
    c.check(0.0, np.zeros(2), R, V, P_V)
    ok_wrong, _ = c.check(0.5, V * 0.5 + 200.0, R, V, P_V)
    ok_good, _ = c.check(1.0, V * 1.0, R, V, P_V)
    assert not ok_wrong and ok_good


def test_fixes_older_than_the_window_do_not_corroborate() -> None:
    c = FixCorroborator(CorroborationConfig(window_s=2.0, accel_sigma_mps2=0.0))
    c.check(0.0, np.zeros(2), R, V, P_V)
    ok, why = c.check(2.5, V * 2.5, R, V, P_V)
    assert not ok and why.startswith("uncorroborated")


def test_the_inertial_displacement_integrates_every_observed_velocity_not_only_the_endpoints() -> None:
    """A 4 s turn from north to south and back, sampled at 2 Hz: the endpoints' trapezoid says 4 s x V,
    the frames in between say the aircraft went south half of the time and ended where it started."""
    c = FixCorroborator(CorroborationConfig(accel_sigma_mps2=0.0))
    north, south = np.array([30.0, 0.0]), np.array([-30.0, 0.0])
    c.check(0.0, np.zeros(2), R, north, P_V)
    for t in (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5):
        c.observe(t, south if 1.0 <= t <= 3.0 else north)
    ok, why = c.check(4.0, np.array([-30.0, 0.0]), R, north, P_V)  # 30 m north for 1 s, 30 m south for 2 s
    assert ok, why
    c = FixCorroborator(CorroborationConfig(accel_sigma_mps2=0.0))
    c.check(0.0, np.zeros(2), R, north, P_V)
    ok, _ = c.check(4.0, np.array([-30.0, 0.0]), R, north, P_V)  # no samples in between: 120 m north expected
    assert not ok


def test_velocity_samples_must_not_go_back_in_time() -> None:
    c = FixCorroborator()
    c.observe(1.0, V)
    with pytest.raises(ValueError, match="back in time"):
        c.observe(0.5, V)


def test_an_independent_view_is_required_when_asked_same_ground_fixes_do_not_corroborate() -> None:
    """A hovering vehicle: two fixes 0.5 s apart agree perfectly (the same wrong peak would too). Asked
    for 10 m of separation, they do not corroborate each other; a consistent fix 12 m away does, also
    from further back than window_s (up to capture_window_s)."""
    still = np.zeros(2)
    c = FixCorroborator(CorroborationConfig(window_s=5.0, capture_window_s=30.0, accel_sigma_mps2=0.0))
    c.check(0.0, np.zeros(2), R, still, P_V)
    ok, why = c.check(0.5, np.zeros(2), R, still, P_V, min_separation_m=10.0)
    assert not ok and why.startswith("no independent view")
    assert c.check(1.0, np.zeros(2), R, still, P_V)[0]  # without the demand, the same fix agrees
    slow = np.array([0.6, 0.0])  # 12 m north in 20 s
    c = FixCorroborator(CorroborationConfig(window_s=5.0, capture_window_s=30.0, accel_sigma_mps2=0.0))
    c.check(0.0, np.zeros(2), R, slow, P_V)
    for t in np.arange(0.5, 20.0, 0.5):
        c.observe(float(t), slow)
    ok, why = c.check(20.0, np.array([12.0, 0.0]), R, slow, P_V, min_separation_m=10.0)
    assert ok, why
    ok, why = c.check(20.5, np.array([12.3, 0.0]), R, slow, P_V)  # the same, not asked: only the last 5 s count
    assert ok and why == ""
    c = FixCorroborator(CorroborationConfig(window_s=5.0, capture_window_s=30.0, accel_sigma_mps2=0.0))
    c.check(0.0, np.zeros(2), R, slow, P_V)
    ok, why = c.check(20.0, np.array([12.0, 0.0]), R, slow, P_V)
    assert not ok and why.startswith("uncorroborated (no other fix in the last 5 s)")


def test_an_independent_but_inconsistent_view_does_not_corroborate() -> None:
    c = FixCorroborator(CorroborationConfig(accel_sigma_mps2=0.0))
    c.check(0.0, np.zeros(2), R, V, P_V)
    ok, why = c.check(1.0, V * 1.0 + np.array([0.0, 40.0]), R, V, P_V, min_separation_m=10.0)
    assert not ok and why.startswith("inconsistent")


def test_attitude_offset_is_zero_for_the_true_attitude_and_h_tan_roll_for_a_roll_error() -> None:
    nadir = np.array([0.0, 0.0, 1.0])
    level = rotation_body_to_ned((0.0, 0.0, 0.3))
    assert np.allclose(attitude_offset_ne_m(nadir, level, 500.0, level, 500.0), 0.0)
    # true roll +1 degree (right wing down), heading north: the body z axis, and the nadir camera with it,
    # tilts to the west by h tan(1 deg); with a level estimate a perfect matcher's fix lies that far west
    rolled = rotation_body_to_ned((math.radians(1.0), 0.0, 0.0))
    north_east = attitude_offset_ne_m(nadir, rolled, 500.0, rotation_body_to_ned((0.0, 0.0, 0.0)), 500.0)
    assert north_east[0] == pytest.approx(0.0, abs=1e-9)
    assert north_east[1] == pytest.approx(-500.0 * math.tan(math.radians(1.0)), rel=1e-9)


def test_protection_level_is_3035_times_the_largest_horizontal_sigma() -> None:
    cov = np.zeros((2, 3, 3))
    cov[0, :2, :2] = [[9.0, 0.0], [0.0, 4.0]]
    cov[1, :2, :2] = [[2.0, 1.0], [1.0, 2.0]]  # eigenvalues 1 and 3
    cov[:, 2, 2] = 100.0  # vertical plays no part
    assert protection_levels_m(cov) == pytest.approx(HPL_99_FACTOR * np.sqrt([9.0, 3.0]))


def test_matcher_errors_stay_correlated_while_hovering() -> None:
    """tau = footprint / (2 v): a fixed-wing aircraft at 45 m/s under a 2 km footprint gives 22 s; a
    quadcopter hovering under a 6 m footprint keeps seeing that ground, so two fixes 1 s apart share most
    of their matching error (rho = exp(-1 / tau) > 0.8), however slowly it drifts."""
    assert matcher_correlation_s(2000.0, 45.0) == pytest.approx(2000.0 / 90.0)
    for speed in (0.0, 0.1, HOVER_SPEED_MPS):
        tau = matcher_correlation_s(6.0, speed)
        assert tau == pytest.approx(6.0 / (2.0 * HOVER_SPEED_MPS))
        assert math.exp(-1.0 / tau) > 0.8
    assert matcher_correlation_s(6.0, 3.0) == pytest.approx(1.0)


def test_a_consistent_fix_whose_peak_does_not_stand_out_is_refused_but_still_corroborates() -> None:
    """Asked for a peak ratio of 1.5: an independent, consistent fix with ratio 1.3 is refused, naming
    the ratio; it is held, so a later consistent fix with ratio 2 is corroborated by it (the first fix
    has left the 15 s window by then); not asked, the ratio-1.3 fix passes."""
    slow = np.array([1.0, 0.0])

    def flown(asked: float) -> tuple[FixCorroborator, tuple[bool, str]]:
        c = FixCorroborator(CorroborationConfig(window_s=5.0, capture_window_s=15.0, accel_sigma_mps2=0.0))
        c.check(0.0, np.zeros(2), R, slow, P_V)
        for t in np.arange(0.5, 12.0, 0.5):
            c.observe(float(t), slow)
        return c, c.check(12.0, np.array([12.0, 0.0]), R, slow, P_V, 0.0, 1.0, 10.0, 1.3, asked)

    c, (ok, why) = flown(1.5)
    assert not ok and why.startswith("peak not distinct enough") and "1.3 < 1.5" in why
    for t in np.arange(12.5, 22.5, 0.5):
        c.observe(float(t), slow)
    assert c.check(22.5, np.array([22.5, 0.0]), R, slow, P_V, 0.0, 1.0, 10.0, 2.0, 1.5) == (True, "")
    _, (ok, why) = flown(1.0)
    assert ok, why


def _separation() -> SolutionSeparation:
    """A vision-free solution at 0, 1, 2 s: at (0, 0), (10, 0), (20, 0) m north, east; sigma 3, 5, 30 m."""
    t = np.array([0.0, 1.0, 2.0])
    ne = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    cov = np.array([np.eye(2) * s**2 for s in (3.0, 5.0, 30.0)])
    return SolutionSeparation(t, ne, cov, np.array([-5.0]), 1.0)


def test_separation_gate_is_the_chi_square_quantile_on_the_summed_covariances() -> None:
    sep = _separation()
    assert sep.gate == pytest.approx(chi2.ppf(SEPARATION_PROBABILITY, 2)) == pytest.approx(13.8155, abs=1e-4)
    # at t = 1.5 s the latest output is t = 1 s: (10, 0) m, sigma 5 m; fix sigma 2 m, other 1 m: S = 30 m^2 per axis
    radius = math.sqrt(sep.gate * 30.0)
    other = np.eye(2) * 1.0
    ok, why = sep.check(1.5, np.array([10.0, 0.0]) + 0.99 * radius * np.array([0.6, 0.8]), R, other)
    assert ok and why == ""
    ok, why = sep.check(1.5, np.array([10.0, 0.0]) + 1.01 * radius * np.array([0.6, 0.8]), R, other)
    assert not ok
    assert why == f"separated from the vision-free solution (d^2 {1.01**2 * sep.gate:.3g} > {sep.gate:.3g})"


def test_separation_uses_the_latest_output_at_or_before_the_capture_time_never_a_later_one() -> None:
    sep = _separation()
    fix = np.array([10.0, 0.0])
    # at 1.99 s the reference is still the 1 s output (sigma 5 m): a fix 40 m from it is far beyond the gate,
    # although the 2 s output (sigma 30 m) would pass it
    assert not sep.check(1.99, fix + np.array([40.0, 0.0]), R, np.zeros((2, 2)))[0]
    assert sep.check(2.0, fix + np.array([40.0, 0.0]), R, np.zeros((2, 2)))[0]
    assert sep.check(1.0, fix, R, np.zeros((2, 2)))[0]


def test_separation_passes_fixes_before_the_first_output_and_checks_its_arrays() -> None:
    sep = _separation()
    assert sep.check(-0.5, np.array([1e6, 1e6]), R, np.zeros((2, 2))) == (True, "")
    with pytest.raises(ValueError, match="arrays"):
        SolutionSeparation(sep.t_s, sep.ne_m[:2], sep.cov_ne_m2, sep.gnss_s, 1.0)
    with pytest.raises(ValueError, match="probability"):
        SolutionSeparation(sep.t_s, sep.ne_m, sep.cov_ne_m2, sep.gnss_s, 1.0, probability=1.0)


def test_vision_free_separation_is_the_solution_in_local_north_east_with_its_horizontal_covariance() -> None:
    enu = EnuFrame(math.radians(-8.42), math.radians(-74.55))
    # 300 m north and 400 m east of the origin, on the ellipsoid as the fixes are, at 1000 m height
    lat, lon, _ = enu.to_geodetic(np.array([[0.0, 0.0, 0.0], [400.0, 300.0, 0.0]]))
    cov = np.zeros((2, 15, 15))
    cov[:, 0:3, 0:3] = np.array([[4.0, 1.0, 7.0], [1.0, 9.0, 7.0], [7.0, 7.0, 50.0]])  # NED m^2
    zeros = np.zeros((2, 3))
    solution = NavSolution(
        np.array([0.0, 0.1]), lat, lon, np.full(2, 1000.0), zeros, zeros, zeros, zeros, cov, (), np.nan
    )
    sep = vision_free_separation(solution, enu, np.array([3.0, 1.0]), 1.0)
    np.testing.assert_allclose(sep.ne_m, [[0.0, 0.0], [300.0, 400.0]], atol=1e-6)
    np.testing.assert_array_equal(sep.cov_ne_m2[1], [[4.0, 1.0], [1.0, 9.0]])
    np.testing.assert_array_equal(sep.t_s, solution.t_s)
    np.testing.assert_array_equal(sep.gnss_s, [1.0, 3.0])


def test_separation_is_off_while_gnss_positions_arrive() -> None:
    """A spoofed receiver drags the vision-free solution with it: fixes are tested only once the receiver
    has delivered no position for gnss_in_use_s."""
    base = _separation()
    sep = SolutionSeparation(base.t_s, base.ne_m, base.cov_ne_m2, np.array([0.5, 1.2]), 0.5)
    far = np.array([1000.0, 0.0])
    assert sep.check(1.6, far, R, np.zeros((2, 2))) == (True, "")  # 0.4 s after a GNSS position
    assert not sep.check(1.7, far, R, np.zeros((2, 2)))[0]  # 0.5 s after it: coasting, tested
    assert not sep.check(0.4, far, R, np.zeros((2, 2)))[0]  # before the first GNSS position


def test_an_update_may_not_move_the_estimate_outside_the_vision_free_bound_unless_it_comes_closer() -> None:
    """At 1.5 s the reference is (10, 0) m with sigma 5 m, plus 1 m^2 of registration: S = 26 m^2 per axis."""
    sep = _separation()
    other = np.eye(2) * 1.0
    radius = math.sqrt(sep.gate * 26.0)
    ref, out = np.array([10.0, 0.0]), np.array([0.6, 0.8])
    inside, outside = ref + 0.99 * radius * out, ref + 1.01 * radius * out
    assert sep.allows_update(1.5, outside, inside, other)  # into the bound
    assert sep.allows_update(1.5, ref, inside, other)  # within it
    assert not sep.allows_update(1.5, ref, outside, other)  # out of it
    assert not sep.allows_update(1.5, outside, ref + 1.5 * radius * out, other)  # further out
    assert sep.allows_update(1.5, ref + 3.0 * radius * out, ref + 2.0 * radius * out, other)  # back towards it
    assert sep.allows_update(-0.5, ref, ref + 1e6, other)  # before the first output: untested
    gnss_on = SolutionSeparation(sep.t_s, sep.ne_m, sep.cov_ne_m2, np.array([1.2]), 0.5)
    assert gnss_on.allows_update(1.5, ref, outside, other)  # 0.3 s after a GNSS position: untested
