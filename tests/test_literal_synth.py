"""Yosys area of svm_literal (N1, N3, N9): one DSP48 per multiplier, the EXP table in block RAM, no latches."""

from __future__ import annotations

import shutil

import pytest

from harness.hw.synth import LITERAL_TOP, PAPER_AREA, SynthError, literal_area

_TOOLS = [tool for tool in ("ghdl", "yosys") if shutil.which(tool) is None]
needs_tools = pytest.mark.skipif(
    bool(_TOOLS), reason=f"{' and '.join(_TOOLS)} not on PATH: install with 'sudo apt-get install ghdl yosys'"
)


@needs_tools
@pytest.mark.slow  # Yosys takes 45 to 60 s per architecture: `make test-slow` (the cocotb testbench of N9 stays)
@pytest.mark.parametrize(("arch", "neurons"), [("N1", 1), ("N3", 3), ("N9", 9)])
def test_literal_area(arch: str, neurons: int) -> None:
    """Per neuron a square and a width multiply, plus the alpha multiply: 17-bit magnitudes, one DSP48 each;
    smaller than the paper's static design of the same architecture (LUTs)."""
    report = literal_area(arch)
    assert report.top == LITERAL_TOP and report.generics == {"NEURONS": str(neurons), "MAX_SV": "128"}
    assert report.latches == 0
    assert report.dsp48 == 2 * neurons + 1
    assert report.bram >= 2  # the 4096 x 17 EXP table
    assert report.luts < PAPER_AREA[arch][0]


def test_the_rom_has_no_literal_datapath() -> None:
    with pytest.raises(SynthError, match="no neurons"):
        literal_area("ROM")


@needs_tools
@pytest.mark.slow  # two more Yosys runs of 20 to 30 s
def test_the_constant_model_variant_folds_into_less_logic() -> None:
    """LOADABLE = false with memories of the model's support vectors only: fewer LUTs and flip-flops than
    the loadable core of the same architecture, the same multipliers."""
    loadable, constants = literal_area("N1"), literal_area("N1", loadable=False)
    assert constants.generics == {"NEURONS": "1", "MAX_SV": "58", "LOADABLE": "false"}
    assert constants.luts < 0.8 * loadable.luts and constants.ffs < loadable.ffs
    assert constants.dsp48 == loadable.dsp48 == 3 and constants.latches == 0
