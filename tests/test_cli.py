"""The command line as a user meets it: usage errors and interrupts end with a status and a message,
never a traceback."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import REPO
from .test_mission import SHORT


def _harness(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=120
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((), "Usage"),
        (("--bogus",), "No such option: --bogus"),
        (("frobnicate",), "No such command 'frobnicate'"),
        (("run", "--nope"), "No such option: --nope"),
    ],
    ids=["no-arguments", "unknown-option", "unknown-command", "unknown-run-option"],
)
def test_usage_errors_exit_2_without_a_traceback(args: tuple[str, ...], message: str, tmp_path: Path) -> None:
    proc = _harness(*args, cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stdout + proc.stderr
    assert message in proc.stdout + proc.stderr


def test_sigterm_ends_a_run_with_130_and_leaves_nothing(tmp_path: Path) -> None:
    """What `timeout` and CI cancellation send: the run stops, says so, exits 130, and no results folder
    (complete or staged) is left behind."""
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT.format(seed=5))
    results = tmp_path / "runs"
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.cli", "run", str(scenario), "--results", str(results), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    time.sleep(4.0)  # inside the flight or the camera stage
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not results.exists() or not any(results.iterdir())
