"""DOP per epoch of a batch (aimed at mutants that survived tests/test_gnss_geometry.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.sensors.gnss.almanac import dop

from .test_gnss_geometry import _dop_reference


def test_every_dop_is_computed_per_epoch_of_a_batch() -> None:
    az = np.radians(np.tile([0.0, 90.0, 180.0, 270.0, 45.0], (2, 1)))
    el = np.radians(np.tile([20.0, 35.0, 50.0, 25.0, 80.0], (2, 1)))
    used = np.array([[True, True, True, True, False], [True, True, True, False, False]])  # 4 and 3 satellites
    d = dop(az, el, used)
    expected = _dop_reference(az[0, :4], el[0, :4])
    for k, value in enumerate((d.gdop, d.pdop, d.hdop, d.vdop, d.tdop)):
        assert value.shape == (2,) and math.isnan(value[1])
        assert value[0] == pytest.approx(expected[k], rel=1e-12)
