"""`harness reproduce` and `harness reproduce --check` from the command line, on a tiny stand-in
for the canonical `default` scenario (same name, a short flight)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

TINY_DEFAULT = """
name = "default"
description = "a tiny stand-in for the default scenario"
seed = 5
[map]
size_px = [1024, 1024]
[flight]
speed_mps = 45.0
waypoints_deg = [[-23.2022, -45.9000, 300.0], [-23.1990, -45.9000, 300.0]]
[camera]
size_px = [160, 120]
rate_hz = 1.0
[gnss]
outages = [{ start_s = 10.0, end_s = 20.0 }]
[pipelines]
compare = ["canny"]
"""


def _reproduce(tmp_path: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "harness", "reproduce", "--only", "default", "--quiet"]
        + ["--scenarios", str(tmp_path / "scenarios"), "--results", str(tmp_path / "results"), *extra],
        capture_output=True,
        text=True,
    )


def test_check_passes_on_a_fresh_rerun_and_fails_on_a_changed_number(tmp_path: Path) -> None:
    """Written with the navigation runs on 2 processes, checked with 1: the page must not depend on it."""
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "default.toml").write_text(TINY_DEFAULT)
    written = _reproduce(tmp_path, "--workers", "2")
    assert written.returncode == 0, written.stderr
    page = tmp_path / "results" / "default.md"
    assert "Made with Python" in page.read_text() and "scipy" in page.read_text()

    same = _reproduce(tmp_path, "--check", "-j", "1")
    assert same.returncode == 0, same.stdout + same.stderr
    assert "reference pages reproduce: identical" in same.stdout

    text = page.read_text()
    row = next(line for line in text.splitlines() if line.startswith("| canny"))
    cells = row.split("|")
    cells[3] = re.sub(r"\d+\.\d+", lambda m: f"{float(m.group()) * 1.5 + 1:.2f}", cells[3])  # the RMS column
    page.write_text(text.replace(row, "|".join(cells)))
    changed = _reproduce(tmp_path, "--check")
    assert changed.returncode == 1
    assert "EXCEEDS statistic tolerance" in changed.stdout and "RMS (m)" in changed.stdout
    assert "beyond tolerance" in changed.stderr and "Traceback" not in changed.stderr
