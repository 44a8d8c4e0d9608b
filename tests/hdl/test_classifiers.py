"""svm_core (N1, N3, N9) and svm_rom (ROM) in GHDL: the cocotb testbench, the generic guard, cosim.characterise."""

from __future__ import annotations

import dataclasses
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.hdl import require_ghdl

require_ghdl()

from harness.hw.cosim import GHDL_ARGS, HDL_LIBRARY, characterise, classifier_generics, run_bench  # noqa: E402
from harness.hw.cosim_bench import ENV_ARCH, ENV_INPUT  # noqa: E402
from harness.hw.timing import ARCHITECTURES, Architecture  # noqa: E402
from harness.vision.fixedpoint import FixedPointModel  # noqa: E402
from harness.vision.svr import load_model  # noqa: E402
from harness.vision.windows import all_patterns  # noqa: E402

ARCHS = list(ARCHITECTURES.values())
IDS = [a.id for a in ARCHS]


@pytest.mark.parametrize("arch", ARCHS, ids=IDS)
def test_classifier_testbench(arch: Architecture, rtl: Path, reference: Path) -> None:
    """All 512 windows in order and shuffled with gaps, reset mid-computation: bit-exact, exact latency."""
    env = {ENV_ARCH: arch.id, ENV_INPUT: str(reference)}
    run_bench(rtl, arch.hdl_toplevel, "tests.hdl.classifier_tb", classifier_generics(arch), env)


@pytest.mark.parametrize("neurons", [0, 2, 4])
def test_illegal_neurons_fail_elaboration(neurons: int, rtl: Path) -> None:
    run = subprocess.run(
        ["ghdl", "-r", *GHDL_ARGS, f"--workdir={rtl}", f"--work={HDL_LIBRARY}", "svm_core", f"-gNEURONS={neurons}"],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert run.returncode != 0
    assert f"NEURONS must be 1 (N#1), 3 (N#3) or 9 (N#9), got {neurons}" in run.stdout + run.stderr


@pytest.fixture(scope="module")
def own_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A cache folder of this module's own, so the first characterisation is a miss whatever ran before
    (an rtl-* detector test fills the session's cache with the same tables)."""
    return tmp_path_factory.mktemp("characterise-cache")


@pytest.mark.parametrize("arch", ARCHS, ids=IDS)
def test_characterise(
    arch: Architecture, fixed: FixedPointModel, own_cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """cosim.characterise: the model's decisions and acc + bias, the formula's cycles, then a cache hit."""
    monkeypatch.setenv("HARNESS_CACHE_DIR", str(own_cache))
    first = characterise(arch.id)
    assert not first.cache_hit
    np.testing.assert_array_equal(first.decisions, fixed.classify(all_patterns()))
    np.testing.assert_array_equal(first.accumulators, fixed.decision(all_patterns()))
    assert first.cycles_per_window == first.latency_cycles == arch.cycles_per_window(fixed.n_sv)
    again = characterise(arch.id.lower())
    assert again.cache_hit
    assert again.sim_wall_s == first.sim_wall_s
    np.testing.assert_array_equal(again.accumulators, first.accumulators)


def test_characterise_another_model(fixed: FixedPointModel) -> None:
    """A model other than the shipped one gets its own package and build, and its own results."""
    model = load_model()
    coef = model.dual_coef.copy()
    coef[np.argmax(np.abs(coef))] *= -1.0
    other = dataclasses.replace(model, dual_coef=coef)
    result = characterise("ROM", other)
    expected = FixedPointModel.from_model(other)
    assert result.model_hash == expected.model_hash != fixed.model_hash
    np.testing.assert_array_equal(result.accumulators, expected.decision(all_patterns()))
    assert not np.array_equal(result.decisions, fixed.classify(all_patterns()))
