"""FPGA area of the paper-literal datapath ``svm_literal`` (N1, N3, N9), through :func:`harness.hw.synth.synthesize`.

The same flow and cache as the binary datapath (GHDL synthesis to Verilog, Yosys ``synth_xilinx -family
xc7 -flatten``); the model lives in on-chip memories written at run time, so the area does not depend
on the trained model, only on ``NEURONS`` and ``MAX_SV``.
"""

from __future__ import annotations

from harness.hw.synth import AreaReport, SynthError, synthesize
from harness.hw.timing import get_architecture

__all__ = ["LITERAL_TOP", "DEFAULT_MAX_SV", "literal_area"]

LITERAL_TOP = "svm_literal"
DEFAULT_MAX_SV = 128  # the entity's default: support vectors its memories hold


def literal_area(arch: str, *, max_sv: int = DEFAULT_MAX_SV, use_cache: bool = True) -> AreaReport:
    """Yosys cell counts (LUTs, FFs, DSP48, BRAM, CARRY4, ...) of ``svm_literal`` with the neurons of
    ``arch`` (N1, N3 or N9) and memories for ``max_sv`` support vectors; cached like every synthesis.

    Raises :class:`~harness.hw.synth.SynthError` for the ROM (it has no neurons) or when a tool fails.
    """
    spec = get_architecture(arch)
    if not spec.neurons:
        raise SynthError(f"{spec.id} has no neurons: the literal datapath comes as N1, N3 or N9")
    return synthesize(
        spec.id, top=LITERAL_TOP, generics={"NEURONS": spec.neurons, "MAX_SV": max_sv}, use_cache=use_cache
    )
