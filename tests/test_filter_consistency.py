"""Filter consistency with the realistic receiver: time-averaged NEES and NIS inside their chi-square bands.

The flight is the scenarios' route over Sao Jose dos Campos (a 2.2 km x 2 km rectangle at 400 m,
45 m/s, about 172 s), flown once in JSBSim and shared by every case. Per seed the industrial IMU,
the barometer ([baro] defaults: 0.5 m noise, 2 m / 300 s Gauss-Markov bias), the receiver
(:func:`simulate_gnss` with the case's ``[gnss]`` section) and the initial errors (drawn from the
filter's initial sigmas) are all redrawn; the sensors are fed as :mod:`harness.navigation` feeds
them (GNSS position with its error terms, Doppler velocity, baro with its bias term).

Consistency (Bar-Shalom, Li and Kirubarajan, ch. 5.4): over N independent runs, the ensemble
average of an n-dimensional NEES (or NIS) at each time lies in ``[chi2_{N n}(0.025),
chi2_{N n}(0.975)] / N`` for a consistent filter; its time average is checked against that band.

Reached with N = 8 (seeds 0..7; bands 3 dof [1.55, 4.92], 1 dof [0.27, 2.19]), and before the GNSS
error terms, Doppler velocity and baro bias state (same runs and seeds through the previous
commit's receiver and filter, where baro was only a fallback), see ``CASES``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.stats import chi2

from harness.flight.jsbsim_flight import Waypoint, fly_waypoints
from harness.flight.trajectory import Trajectory
from harness.fusion import FilterConfig, NavSolution, baro_measurements, nees, perturbed_init, run_filter
from harness.navigation import gnss_measurements
from harness.resources import SCENARIOS_DIR
from harness.rng import generator
from harness.scenario import GnssConfig, load_scenario
from harness.sensors.baro import simulate_baro
from harness.sensors.gnss.setup import receiver_inputs, simulate_gnss
from harness.sensors.imu import simulate_imu

SCENARIOS = SCENARIOS_DIR
N_RUNS = 8
BAND = 0.95


@dataclass(frozen=True)
class Case:
    """A GNSS condition: the ``[gnss]`` section of a scenario file (or the default one at ``start_local_h``)."""

    id: str
    scenario: str | None  # file under harness/scenarios/, None: GnssConfig(start_local_h=14)
    reached: str  # figures measured when the bounds were set (for the record, not asserted)

    def gnss(self) -> GnssConfig:
        if self.scenario is None:
            return GnssConfig(start_local_h=14.0)
        return load_scenario(SCENARIOS / self.scenario).gnss


CASES = [
    Case("day", None, "pos NEES 528 -> 1.93, vel 1.15 -> 2.65; NIS gnss 0.48 -> 2.90, vel 2.86, baro 0.93"),
    Case("evening-bubble", "sjc-evening-bubble.toml", "pos NEES 544 -> 3.32, vel 1.14 -> 2.93; NIS gnss 0.28 -> 2.85"),
    Case("jamming", "jammer-on-route.toml", "pos NEES 117 -> 2.05, vel 1.90 -> 2.55; NIS gnss 2.41 -> 2.91"),
]


@pytest.fixture(scope="module")
def route() -> Trajectory:
    """The route of the bubble and jammer scenarios (the jammer sits under its north leg)."""
    flight = load_scenario(SCENARIOS / "jammer-on-route.toml").flight
    assert flight.waypoints_deg is not None
    waypoints = [Waypoint(math.radians(lat), math.radians(lon), h) for lat, lon, h in flight.waypoints_deg]
    return fly_waypoints(waypoints, flight.speed_mps).trajectory


def run(route: Trajectory, case: Case, seed: int) -> NavSolution:
    """One Monte-Carlo run: every sensor and the initial error drawn from ``seed``."""
    inputs = receiver_inputs(case.gnss(), math.radians(-23.2), math.radians(-45.9))
    epochs = simulate_gnss(route, inputs, seed)
    baro = simulate_baro(route, seed=seed)
    config = FilterConfig()
    init = perturbed_init(route.at(0.0), config, generator(seed, "test.init"))
    imu = simulate_imu(route, "industrial", 200.0, seed=seed)
    return run_filter(imu, [*gnss_measurements(epochs), *baro_measurements(baro)], init, config)


def band(dof: int, n_runs: int) -> tuple[float, float]:
    """The two-sided ``BAND`` interval of the average of ``n_runs`` chi-square(``dof``) variables."""
    lo, hi = chi2.ppf([0.5 - BAND / 2, 0.5 + BAND / 2], n_runs * dof) / n_runs
    return float(lo), float(hi)


def nis_per_time(runs: list[NavSolution], kind: str) -> np.ndarray:
    """Ensemble-average NIS of the applied ``kind`` updates at each capture time seen in every run."""
    per_run = [{u.t_capture_s: u.nis for u in sol.updates if u.kind == kind and u.accepted} for sol in runs]
    common = sorted(set.intersection(*(set(d) for d in per_run)))
    return np.array([np.mean([d[t] for d in per_run]) for t in common])


# The bubble and jamming cases take 45 to 70 s of a worker each: `make test-slow` (and CI) runs them,
# the fast default keeps the day case (session 13: with all three, `make test` from a fresh clone took
# 15 min 27 s, over its 15-minute budget).
SLOW_CASES = ("evening-bubble", "jamming")


@pytest.mark.parametrize(
    "case", [pytest.param(c, id=c.id, marks=[pytest.mark.slow] if c.id in SLOW_CASES else []) for c in CASES]
)
def test_time_averaged_nees_and_nis_inside_the_95_percent_band(route: Trajectory, case: Case) -> None:
    """NEES of position and velocity (3 dof), NIS of GNSS position and velocity (3) and baro (1)."""
    runs = [run(route, case, seed) for seed in range(N_RUNS)]
    figures = {}
    for block in ("position", "velocity"):
        figures[f"{block} NEES"] = (np.mean([nees(sol, route, block) for sol in runs], axis=0).mean(), 3)
    for kind, dof in (("gnss", 3), ("gnss_vel", 3), ("baro", 1)):
        figures[f"{kind} NIS"] = (nis_per_time(runs, kind).mean(), dof)
    outside = {}
    for name, (value, dof) in figures.items():
        lo, hi = band(dof, N_RUNS)
        if not lo < value < hi:
            outside[name] = f"{value:.2f} not in [{lo:.2f}, {hi:.2f}]"
    assert not outside, outside
