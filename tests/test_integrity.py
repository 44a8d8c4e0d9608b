"""Integrity of visual fixes: fix-to-fix corroboration, the attitude offset of a perfect fix, protection levels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from harness.sensors.camera import rotation_body_to_ned
from harness.vision.integrity import (
    CHI2_2_99,
    HPL_99_FACTOR,
    CorroborationConfig,
    FixCorroborator,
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
