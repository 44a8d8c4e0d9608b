"""The per-run page's sentences about outage ends (``harness.eval.report.outage_verdicts``)."""

from __future__ import annotations

import math

import numpy as np

from harness.eval.report import RunErrors, outage_verdicts
from harness.fusion.ekf import NavSolution
from harness.navigation import NavRun
from harness.vision.avl import AvlFix

LAT0, LON0 = math.radians(45.0), math.radians(7.0)
R_NORTH_M = 6367381.8  # meridian radius of curvature at 45 deg (WGS84), for placing runs north of the truth


def _run(name: str, north_m: float, error_m: float, hpl_m: float, vision: bool) -> RunErrors:
    """A run whose estimate sits ``north_m`` north of a common point for 20 s, GNSS out from 5 to 15 s,
    with the horizontal error ``error_m`` and protection level ``hpl_m`` throughout."""
    t = np.arange(0.0, 20.0, 0.1)
    n = len(t)
    zeros = np.zeros((n, 3))
    lat = np.full(n, LAT0 + north_m / R_NORTH_M)
    solution = NavSolution(
        t, lat, np.full(n, LON0), np.zeros(n), zeros, zeros, zeros, zeros, np.zeros((n, 15, 15)), (), np.nan
    )
    phase = np.array(["nominal"] * n, dtype=object)
    phase[(t >= 5.0) & (t < 15.0)] = "outage"
    fixes = [AvlFix(0, 1.0, True, "", LAT0, LON0, 0.0, 0.0, np.eye(2), 1.0, 2.0, (1.0, 1.0), 0.0, {})] if vision else []
    empty = np.empty(0)
    return RunErrors(
        NavRun(name, solution, fixes, 0.0, "-", 0.0),
        t,
        np.full(n, error_m),
        phase,
        empty,
        empty,
        empty,
        np.full(n, hpl_m),
    )


def test_an_end_worse_than_ins_gnss_says_whether_it_lies_inside_ins_gnss_own_bound() -> None:
    """INS + GNSS ends 10 m off with a 99 % bound of 50 m; "near" ends 30 m off with its estimate 40 m
    from INS + GNSS's (inside that bound), "far" 80 m off, 90 m away (beyond); "better" ends 5 m off."""
    reference = _run("INS + GNSS", 0.0, 10.0, 50.0, vision=False)
    near = _run("near", 40.0, 30.0, 20.0, vision=True)
    far = _run("far", 90.0, 80.0, 20.0, vision=True)
    better = _run("better", 5.0, 5.0, 20.0, vision=True)
    assert abs(near.gap_m(reference, 100) - 40.0) < 0.01
    verdicts = outage_verdicts([reference, near, far, better])
    assert len(verdicts) == 2
    assert verdicts[0].startswith("**near ends the outage at 15 s further off than INS + GNSS")
    assert "30.00 m against 10.00 m" in verdicts[0] and "40.00 m from INS + GNSS's, inside" in verdicts[0]
    assert "(50.00 m)" in verdicts[0]
    assert "far ends" in verdicts[1] and "90.00 m from INS + GNSS's, beyond" in verdicts[1]
