"""Model JSON -> VHDL package of trained constants, and the HDL source list in compile order.

The package ``hdl/generated/svm_model_pkg.vhd`` holds everything the RTL needs from the trained
model, quantised by :class:`~harness.vision.fixedpoint.FixedPointModel`: the support vectors as
9-bit windows (bit ``k`` = dimension ``k = 3 r + c``), the alpha magnitudes (UQ(I).(17-I)) and
signs, the 10-entry EXP table (UQ0.17), the bias and the accumulator width, and two 512-entry
tables over the window pattern index: the edge decision (the truth-table ROM) and the value
``acc + bias`` it comes from. The header names the model hash; the file is never edited by hand.

The package ``hdl/generated/svm_literal_model_pkg.vhd`` holds the same model quantised for the
paper-literal datapath (:class:`~harness.hw.literal_model.LiteralModel`), in the write port's word
formats: what ``svm_literal`` with ``LOADABLE = false`` is built with. :func:`write_model_package`
writes both.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.hw.literal_model import LiteralModel
from harness.resources import HDL_DIR
from harness.vision.fixedpoint import EXP_FRAC_BITS, MAG_BITS, FixedPointModel
from harness.vision.svr import DEFAULT_MODEL_PATH, load_model
from harness.vision.windows import N_PATTERNS, all_patterns

__all__ = [
    "FILES_LIST",
    "MODEL_PACKAGE_PATH",
    "LITERAL_PACKAGE_PATH",
    "render_literal_package",
    "hdl_sources",
    "render_model_package",
    "write_model_package",
]

MODEL_PACKAGE_PATH = HDL_DIR / "generated" / "svm_model_pkg.vhd"
LITERAL_PACKAGE_PATH = HDL_DIR / "generated" / "svm_literal_model_pkg.vhd"
_WORDS_PER_LINE = 6  # 18-bit hexadecimal words per line of the literal package's aggregates
FILES_LIST = HDL_DIR / "files.txt"  # compile order, shared by simulation and synthesis
_WINDOWS_PER_LINE = 8  # elements per line of the support-vector aggregate
_NUMBERS_PER_LINE = 4  # elements per line of the to_unsigned / to_signed aggregates
_BITS_PER_LINE = 64  # characters of a long bit-string literal per line


def hdl_sources() -> list[Path]:
    """The VHDL sources in compile order, from ``hdl/files.txt`` (paths relative to ``hdl/``; ``#`` comments)."""
    lines = (line.split("#", 1)[0].strip() for line in FILES_LIST.read_text(encoding="utf-8").splitlines())
    return [HDL_DIR / line for line in lines if line]


def _window_literal(bits: np.ndarray) -> str:
    """A 9-bit window as a VHDL string literal, bit 8 first (dimension k is bit k)."""
    return '"' + "".join(str(int(b)) for b in bits[::-1]) + '"'


def _array_lines(items: list[str], per_line: int = _NUMBERS_PER_LINE) -> str:
    """Positional aggregate elements, ``per_line`` per line, indented for the package body."""
    rows = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return ",\n".join(f"    {row}" for row in rows)


def _bit_string(bits: np.ndarray) -> str:
    """A long std_logic_vector literal, ascending index order, split into concatenated lines."""
    text = "".join(str(int(b)) for b in bits)
    chunks = [f'"{text[i : i + _BITS_PER_LINE]}"' for i in range(0, len(text), _BITS_PER_LINE)]
    return "\n    & ".join(chunks)


def render_model_package(fixed: FixedPointModel) -> str:
    """The text of ``svm_model_pkg.vhd`` for a quantised model.

    Raises ``ValueError`` when ``acc + bias`` of some window does not fit the accumulator width
    (the RTL adds the bias in ``acc_bits`` bits).
    """
    patterns = all_patterns()
    decision = fixed.decision(patterns)
    limit = 1 << (fixed.acc_bits - 1)
    if np.any(decision >= limit) or np.any(decision < -limit):
        raise ValueError(f"acc + bias exceeds the {fixed.acc_bits}-bit accumulator on some window")
    edges = (decision >= 0).astype(np.uint8)
    formats = "\n".join(f"--   {name:<19} {fmt}" for name, fmt in fixed.describe().items())
    svs = _array_lines([_window_literal(sv) for sv in fixed.support_vectors], _WINDOWS_PER_LINE)
    alphas = _array_lines([f"to_unsigned({int(a)}, MAG_BITS_c)" for a in fixed.alpha_mag])
    signs = _bit_string(fixed.alpha_negative.astype(np.uint8))
    exp_lut = _array_lines([f"to_unsigned({int(e)}, MAG_BITS_c)" for e in fixed.exp_lut])
    alpha_format = f"UQ{fixed.alpha_int_bits}.{fixed.frac_bits}"
    decisions = _array_lines([f"to_signed({int(d)}, ACC_BITS_c)" for d in decision])
    return f"""\
-- Generated from model {fixed.model_hash} by harness/hw/vhdl_model.py; do not edit.
-- Regenerate: python -c "from harness.hw.vhdl_model import write_model_package; write_model_package()"
--
-- Trained constants of the SVR edge classifier ({fixed.n_sv} support vectors), quantised by
-- harness.vision.fixedpoint.FixedPointModel. Window bit k is input dimension k = 3 r + c of the
-- 3x3 window (row r, column c from the top-left); a pattern index is the window read as unsigned.
-- Fixed-point formats:
{formats}

library ieee;
use ieee.std_logic_1164.all;
use ieee.numeric_std.all;

package svm_model_pkg is

  constant MODEL_HASH_c     : string  := "{fixed.model_hash}";
  constant N_DIMS_c         : natural := 9;  -- inputs per window
  constant N_PATTERNS_c     : natural := {N_PATTERNS};  -- binary 3x3 windows
  constant N_SV_c           : natural := {fixed.n_sv};  -- support vectors (machines)
  constant MAG_BITS_c       : natural := {MAG_BITS};  -- unsigned magnitudes of alpha and EXP
  constant EXP_FRAC_BITS_c  : natural := {EXP_FRAC_BITS};  -- EXP table: UQ0.{EXP_FRAC_BITS}
  constant ALPHA_INT_BITS_c : natural := {fixed.alpha_int_bits};  -- alpha: sign + {alpha_format}
  constant ACC_BITS_c       : natural := {fixed.acc_bits};  -- signed accumulator, bias and acc + bias

  subtype window_t is std_logic_vector(N_DIMS_c - 1 downto 0);
  subtype mag_t is unsigned(MAG_BITS_c - 1 downto 0);
  subtype acc_t is signed(ACC_BITS_c - 1 downto 0);
  type window_array_t is array (natural range <>) of window_t;
  type mag_array_t is array (natural range <>) of mag_t;
  type acc_array_t is array (natural range <>) of acc_t;

  -- support vector j, bit k = dimension k
  constant SUPPORT_VECTORS_c : window_array_t(0 to N_SV_c - 1) := (
{svs}
  );

  -- |alpha_j|, {alpha_format}
  constant ALPHA_MAG_c : mag_array_t(0 to N_SV_c - 1) := (
{alphas}
  );

  -- sign of alpha_j ('1' = negative: the product is subtracted)
  constant ALPHA_NEG_c : std_logic_vector(0 to N_SV_c - 1) :=
    {signs};

  -- exp(-gamma d), UQ0.{EXP_FRAC_BITS}, index = Hamming distance d = 0..9
  constant EXP_LUT_c : mag_array_t(0 to N_DIMS_c) := (
{exp_lut}
  );

  -- bias, added to the accumulator before the sign test
  constant BIAS_c : acc_t := to_signed({fixed.bias_q}, ACC_BITS_c);

  -- truth-table ROM: edge decision of pattern i (acc + bias >= 0)
  constant EDGE_ROM_c : std_logic_vector(0 to N_PATTERNS_c - 1) :=
    {_bit_string(edges)};

  -- acc + bias of pattern i (the value EDGE_ROM_c is the sign test of)
  constant DECISION_ROM_c : acc_array_t(0 to N_PATTERNS_c - 1) := (
{decisions}
  );

end package svm_model_pkg;
"""


def render_literal_package(literal: LiteralModel) -> str:
    """The text of ``svm_literal_model_pkg.vhd``: ``literal``'s words per memory (:meth:`LiteralModel.port_words`)."""
    words = literal.port_words()

    def aggregate(values: list[int]) -> str:
        return _array_lines([f'18x"{v:05X}"' for v in values], _WORDS_PER_LINE)

    return f"""\
-- Generated from model {literal.model_hash} by harness/hw/vhdl_model.py; do not edit.
-- Regenerate: python -c "from harness.hw.vhdl_model import write_model_package; write_model_package()"
--
-- The SVR edge classifier ({literal.n_sv} support vectors) quantised for the paper-literal datapath by
-- harness.hw.literal_model.LiteralModel, in the 18-bit word formats of svm_literal's write port
-- (hdl/svm_literal.vhd): the model a core with LOADABLE = false holds from configuration on.

library ieee;
use ieee.std_logic_1164.all;

package svm_literal_model_pkg is

  constant LIT_MODEL_HASH_c : string  := "{literal.model_hash}";
  constant LIT_N_SV_c       : natural := {literal.n_sv};  -- support vectors

  subtype lit_word_t is std_logic_vector(17 downto 0);
  type lit_word_array_t is array (natural range <>) of lit_word_t;

  -- word 9 j + k: dimension k = 3 r + c of support vector j, signed Q2.16
  constant LIT_SV_c : lit_word_array_t(0 to {len(words["sv"]) - 1}) := (
{aggregate(words["sv"])}
  );

  -- alpha_j: sign (bit 17, '1' = negative) + |alpha_j| UQ5.12
  constant LIT_ALPHA_c : lit_word_array_t(0 to {len(words["alpha"]) - 1}) := (
{aggregate(words["alpha"])}
  );

  -- EXP table entry i = exp(-i / 256), UQ0.17
  constant LIT_EXP_c : lit_word_array_t(0 to {len(words["exp"]) - 1}) := (
{aggregate(words["exp"])}
  );

  -- registers: width factors w_0 .. w_8 (UQ4.13), the bias (signed Q6.12), the index of the last SV
  constant LIT_REGS_c : lit_word_array_t(0 to {len(words["regs"]) - 1}) := (
{aggregate(words["regs"])}
  );

end package svm_literal_model_pkg;
"""


def write_model_package(model_json_path: Path = DEFAULT_MODEL_PATH, out_path: Path = MODEL_PACKAGE_PATH) -> Path:
    """Quantise the model in ``model_json_path`` and write its VHDL package to ``out_path``, and its
    paper-literal package beside it (:data:`LITERAL_PACKAGE_PATH`'s name); return the first path."""
    model = load_model(Path(model_json_path))
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_model_package(FixedPointModel.from_model(model)), encoding="utf-8")
    literal = out.with_name(LITERAL_PACKAGE_PATH.name)
    literal.write_text(render_literal_package(LiteralModel.from_model(model)), encoding="utf-8")
    return out
