"""How a run's cost grows: the default scenario with one pipeline (svr-float), its loop flown 1, 2 and 4
times, its camera at 2, 5 and 10 Hz, and its map at 4k, 8k and 16k pixels square over the same ground
(GSD 1, 0.5 and 0.25 m), so a user can predict a sweep's cost.

Each variant's tile is rendered into the cache first; the table gives the wall time of ``run_mission``
(flight, camera, sensors, matching grid, the reference runs and the pipeline; no tables, plots or
Rerun), the same without decoding the tile, and the time per simulated second and per camera frame.
Goal: linear in flight duration and frames; independent of map size after the first decode. Nothing
is asserted.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from harness.eval.tables import Table
from harness.geo.source import open_tiles
from harness.mission import run_mission
from harness.scenario import Scenario, load_scenario

LOOP = [  # the default scenario's four corners
    [-23.2100, -45.9110, 400.0],
    [-23.1900, -45.9110, 400.0],
    [-23.1900, -45.8890, 400.0],
    [-23.2100, -45.8890, 400.0],
]
END = [-23.2100, -45.9050, 400.0]  # the default loop ends here, on its first leg


def _variants() -> list[tuple[str, str, dict[str, Any]]]:
    out: list[tuple[str, str, dict[str, Any]]] = []
    for loops in (1, 2, 4):
        out.append(("flight duration", f"{loops}x the loop", {"flight": {"waypoints_deg": LOOP * loops + [END]}}))
    for rate in (2.0, 5.0, 10.0):
        out.append(("camera rate", f"{rate:g} Hz", {"camera": {"rate_hz": rate}}))
    for size, gsd in ((4096, 1.0), (8192, 0.5), (16384, 0.25)):
        out.append(("map size", f"{size // 1024}k px at {gsd:g} m", {"map": {"size_px": [size, size], "gsd_m": gsd}}))
    return out


def _measure(scenario: Scenario) -> tuple[float, float, float, int]:
    """(wall s, wall s without the tile decode, simulated s, camera frames) of one run."""
    open_tiles(scenario.map, scenario.seed, scenario.base_dir).close()  # into the cache, outside the measurement
    start = time.perf_counter()
    result = run_mission(scenario)
    wall = time.perf_counter() - start
    decode = result.clock.seconds.get("tiles", 0.0) + result.clock.seconds.get("decode", 0.0)
    return wall, wall - decode, float(result.flight.trajectory.duration_s), len(result.frames)


def main(path: str) -> None:
    base = load_scenario(path).with_overrides({"pipelines": {"compare": ["svr-float"]}})
    rows = []
    for axis, label, overrides in _variants():
        wall, without_decode, sim_s, frames = _measure(base.with_overrides(overrides))
        rows.append(
            (
                axis,
                label,
                f"{sim_s:.0f}",
                str(frames),
                f"{wall:.1f}",
                f"{without_decode:.1f}",
                f"{without_decode / sim_s:.3f}",
                f"{1e3 * without_decode / frames:.0f}",
            )
        )
    columns = (
        "axis",
        "value",
        "flight (s)",
        "frames",
        "wall (s)",
        "wall without tile decode (s)",
        "per simulated second (s)",
        "per frame (ms)",
    )
    print(f"## Growth of `{path}` with one pipeline (svr-float)\n")
    print(Table.build(columns, rows).to_markdown())


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "default")
