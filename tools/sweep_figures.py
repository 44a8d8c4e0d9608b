"""Per sweep and pipeline, the pooled figures the README quotes that the sweep pages do not show:
used / tried fixes, the used fixes inside their own 95 % ellipse (%), and the mean share of time
misled (true error above the 99 % protection level, %), over every run folder of each sweep.

Usage: ``python tools/sweep_figures.py [RUNS]``, RUNS the folder ``harness reproduce`` flies the
canonical sweeps into (default ``results/runs/sweeps``). The worse-than-INS + GNSS counts, median
ends and wrong-fix shares are on the sweep pages themselves (``results/sweeps/<name>.md``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd


def pooled(runs: Path) -> pd.DataFrame:
    """One row per pipeline of the sweep whose run folders are ``runs/*/``: ``runs``, ``used``,
    ``tried``, ``inside_95_pct`` (pooled over the used fixes) and ``misleading_pct`` (mean over runs)."""
    tables = [pd.read_csv(path, index_col="run") for path in sorted(runs.glob("*/table.csv"))]
    if not tables:
        return pd.DataFrame()
    frame = pd.concat(tables)
    frame["inside"] = frame["used_inside_95_fraction"].fillna(0.0) * frame["used"].fillna(0.0)
    grouped = frame.groupby(level=0, sort=False)
    out = pd.DataFrame(
        {
            "runs": grouped.size(),
            "used": grouped["used"].sum(min_count=1),
            "tried": grouped["fixes_tried"].sum(min_count=1),
            "misleading_pct": 100.0 * grouped["misleading_fraction"].mean(),
        }
    )
    out["inside_95_pct"] = 100.0 * grouped["inside"].sum() / out["used"]
    return out


def main(argv: list[str]) -> None:
    root = Path(argv[0] if argv else "results/runs/sweeps")
    for sweep in sorted(p for p in root.iterdir() if p.is_dir()):
        table = pooled(sweep / "runs")
        if not table.empty:
            print(f"## {sweep.name}")
            print(table.to_string(float_format=lambda v: f"{v:.1f}"))


if __name__ == "__main__":
    main(sys.argv[1:])
