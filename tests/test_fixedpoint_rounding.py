"""The quantised SVR constants are the float model's values rounded to nearest, as the formats say.

Formats (harness/vision/fixedpoint.py): ``|alpha|`` is UQ(I).(17-I), a 17-bit magnitude with ``I``
the fewest integer bits (>= 0) for which the largest ``|alpha|`` rounds into ``2^17 - 1``; the EXP
table is ``exp(-gamma d)``, d = 0..9, as UQ0.17 with ``exp(0) = 1`` saturated to ``2^17 - 1``; the
bias is ``round(bias * 2^(17-I))``. One LSB is ``2^-frac``, so rounding to nearest leaves at most half
an LSB, ``2^-(frac+1)``; truncation (floor) leaves up to one.

The expected integers are derived here from the float model (harness/data/svr_model.json) with
Python's ``round``. Round-half-to-even and round-half-away agree unless a scaled value sits exactly
on a half; multiplying by a power of two is exact in binary floating point, and the test checks that
no scaled value of this model is within 1e-6 of a half, so the tie rule cannot matter.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from harness.hw.vhdl_model import MODEL_PACKAGE_PATH
from harness.vision.fixedpoint import FixedPointModel
from harness.vision.svr import SvrModel, load_model

MAG_BITS = 17  # 17-bit unsigned magnitudes in 18-bit sign-magnitude words
MAG_MAX = 2**MAG_BITS - 1
EXP_FRAC = 17  # UQ0.17
N_DISTANCES = 10  # Hamming distances 0..9


@pytest.fixture(scope="module")
def model() -> SvrModel:
    return load_model()


@pytest.fixture(scope="module")
def fixed(model: SvrModel) -> FixedPointModel:
    return FixedPointModel.from_model(model)


def expected_int_bits(model: SvrModel) -> int:
    """The fewest integer bits I >= 0 with round(max|alpha| * 2^(17-I)) <= 2^17 - 1."""
    largest = max(abs(float(a)) for a in model.dual_coef)
    bits = 0
    while round(largest * 2.0 ** (MAG_BITS - bits)) > MAG_MAX:
        bits += 1
    return bits


def _scaled(values: list[float], frac: int) -> list[float]:
    return [v * 2.0**frac for v in values]


def _assert_no_ties(scaled: list[float]) -> None:
    distance = [abs((s - math.floor(s)) - 0.5) for s in scaled]
    assert min(distance) > 1e-6, "a value sits on a rounding tie: the tie rule would matter"


def test_alpha_integer_bits_are_the_fewest_that_fit(model: SvrModel, fixed: FixedPointModel) -> None:
    bits = expected_int_bits(model)
    assert fixed.alpha_int_bits == bits
    assert fixed.frac_bits == MAG_BITS - bits
    assert int(fixed.alpha_mag.max()) <= MAG_MAX
    if bits > 0:  # one bit fewer would overflow the magnitude
        largest = float(np.max(np.abs(model.dual_coef)))
        assert round(largest * 2.0 ** (MAG_BITS - bits + 1)) > MAG_MAX


def test_alpha_magnitudes_are_rounded_to_nearest(model: SvrModel, fixed: FixedPointModel) -> None:
    frac = MAG_BITS - expected_int_bits(model)
    alpha = [float(a) for a in model.dual_coef]
    scaled = _scaled([abs(a) for a in alpha], frac)
    _assert_no_ties(scaled)
    expected = [round(s) for s in scaled]
    got = [int(v) for v in fixed.alpha_mag]
    wrong = [(j, got[j], expected[j]) for j in range(len(expected)) if got[j] != expected[j]]
    assert not wrong, f"alpha magnitudes not round(|alpha| * 2^{frac}): (index, got, expected) {wrong[:5]}"
    assert [bool(v) for v in fixed.alpha_negative] == [a < 0 for a in alpha]


def test_alpha_error_is_at_most_half_an_lsb(model: SvrModel, fixed: FixedPointModel) -> None:
    frac = fixed.frac_bits
    half_lsb = 2.0 ** -(frac + 1)
    error = np.abs(fixed.alpha_mag * 2.0**-frac - np.abs(model.dual_coef))
    assert error.max() <= half_lsb, f"max |alpha| error {error.max():.3g} > half an LSB {half_lsb:.3g}"


def test_exp_table_is_rounded_to_nearest_and_saturates_at_one(model: SvrModel, fixed: FixedPointModel) -> None:
    values = [math.exp(-model.gamma * d) for d in range(N_DISTANCES)]
    scaled = _scaled(values, EXP_FRAC)
    _assert_no_ties(scaled[1:])  # exp(0) = 1 scales to exactly 2^17
    expected = [min(round(s), MAG_MAX) for s in scaled]
    assert expected[0] == MAG_MAX  # 2^17 does not fit 17 bits: saturated
    assert [int(v) for v in fixed.exp_lut] == expected
    half_lsb = 2.0 ** -(EXP_FRAC + 1)
    error = np.abs(fixed.exp_lut * 2.0**-EXP_FRAC - np.array(values))
    assert error[1:].max() <= half_lsb
    assert error[0] == pytest.approx(2.0**-EXP_FRAC)  # saturation costs exactly one LSB


def test_bias_is_rounded_to_nearest(model: SvrModel, fixed: FixedPointModel) -> None:
    frac = MAG_BITS - expected_int_bits(model)
    scaled = model.bias * 2.0**frac
    _assert_no_ties([scaled])
    assert fixed.bias_q == round(scaled)
    assert abs(fixed.bias_q * 2.0**-frac - model.bias) <= 2.0 ** -(frac + 1)


def _vhdl_numbers(text: str, name: str) -> list[int]:
    match = re.search(rf"constant {name}\s*:[^;]*?:=\s*(.*?);", text, re.DOTALL)
    assert match, f"constant {name} not found"
    return [int(v) for v in re.findall(r"to_(?:un)?signed\((-?\d+), \w+\)", match.group(1))]


def test_committed_vhdl_package_holds_the_rounded_constants(model: SvrModel) -> None:
    """The generated package against the float model directly (not against FixedPointModel, which a
    wrong quantisation would change in step with a regenerated package)."""
    text = MODEL_PACKAGE_PATH.read_text(encoding="utf-8")
    bits = expected_int_bits(model)
    frac = MAG_BITS - bits
    int_bits = re.search(r"constant ALPHA_INT_BITS_c\s*:\s*natural\s*:=\s*(\d+);", text)
    assert int_bits and int(int_bits.group(1)) == bits
    assert _vhdl_numbers(text, "ALPHA_MAG_c") == [round(abs(float(a)) * 2.0**frac) for a in model.dual_coef]
    exp = [min(round(math.exp(-model.gamma * d) * 2.0**EXP_FRAC), MAG_MAX) for d in range(N_DISTANCES)]
    assert _vhdl_numbers(text, "EXP_LUT_c") == exp
    assert _vhdl_numbers(text, "BIAS_c") == [round(model.bias * 2.0**frac)]


# --- aimed at mutants that survived the tests above (make mutation) -------------------------------


def synthetic(dual_coef: list[float], bias: float = 0.0) -> SvrModel:
    """An SVR of len(dual_coef) support vectors (windows 0, 1, 2, ...) with the shipped model's gamma."""
    n = len(dual_coef)
    svs = ((np.arange(n)[:, None] >> np.arange(9)[None, :]) & 1).astype(np.uint8)
    return SvrModel(svs, np.array(dual_coef, dtype=np.float64), bias + 0.5, 0.5, 0.7, {}, "0" * 64)


@pytest.mark.parametrize("largest", [0.0, 0.3, 1.0 - 2.0**-17, 1.0 - 2.0**-19, 1.0, 1.5, 3.0, 5.7, 40.0])
def test_alpha_integer_bits_of_synthetic_models(largest: float) -> None:
    """The fewest I >= 0 for any largest |alpha|, including 0 (no bits), values that round up across a
    power of two (1 - 2^-19 needs I = 1) and values just below (1 - 2^-17 fits I = 0)."""
    m = synthetic([largest, -0.5 * largest, 0.25 * largest])
    fixed = FixedPointModel.from_model(m)
    assert fixed.alpha_int_bits == expected_int_bits(m)
    assert int(fixed.alpha_mag.max()) <= MAG_MAX
    if largest == 0.0:
        assert fixed.alpha_int_bits == 0 and not fixed.alpha_mag.any()


@pytest.mark.parametrize(("n_sv", "guard"), [(1, 1), (2, 1), (3, 2), (4, 2), (5, 3), (8, 3), (9, 4)])
def test_accumulator_has_ceil_log2_n_sv_guard_bits_at_least_one(n_sv: int, guard: int) -> None:
    assert FixedPointModel.from_model(synthetic([0.5] * n_sv)).acc_bits == 18 + guard


def test_bias_must_fit_the_accumulator_exactly_to_its_two_limits() -> None:
    """acc_bits = 19 for two support vectors, I = 0: bias_q in [-2^18, 2^18 - 1] fits, one LSB past fails."""
    lsb = 2.0**-MAG_BITS
    limit = 2**18
    for bias_q in (-limit, limit - 1):
        assert FixedPointModel.from_model(synthetic([0.5, -0.5], bias_q * lsb)).bias_q == bias_q
    for bias_q in (-limit - 1, limit):
        with pytest.raises(ValueError, match="does not fit the 19-bit accumulator"):
            FixedPointModel.from_model(synthetic([0.5, -0.5], bias_q * lsb))


def test_only_negative_alphas_carry_the_sign_bit() -> None:
    fixed = FixedPointModel.from_model(synthetic([0.5, 0.0, -0.25]))
    assert fixed.alpha_negative.tolist() == [False, False, True]


def bare(alpha_mag: list[int], negative: list[bool], bias_q: int = 0) -> FixedPointModel:
    """A datapath with EXP = 2^17 at every distance, so each product is |alpha_q| itself (acc_bits 19)."""
    n = len(alpha_mag)
    svs = np.zeros((n, 9), np.uint8)
    return FixedPointModel(
        svs, np.array(alpha_mag), np.array(negative), np.full(10, 1 << 17), bias_q, 0, 19, "0" * 64
    )  # fmt: skip


def test_accumulator_range_is_the_signed_width_exactly() -> None:
    """19-bit two's complement holds -2^18 .. 2^18 - 1; one past either end raises."""
    window = np.zeros((1, 9), np.uint8)
    ok = [([131071, 131072], [False, False], 2**18 - 1), ([131072, 131072], [True, True], -(2**18))]
    for mags, neg, acc in ok:
        assert bare(mags, neg).accumulator(window).tolist() == [acc]
    for mags, neg in (([131072, 131072], [False, False]), ([131072, 131073], [True, True])):
        with pytest.raises(OverflowError, match="accumulator exceeds 19 bits"):
            bare(mags, neg).accumulator(window)


def test_decision_zero_is_an_edge() -> None:
    """Edge when acc + bias >= 0 (the sign bit is 0): a decision of exactly 0 is an edge, -1 is not."""
    window = np.zeros((1, 9), np.uint8)
    for bias_q, edge in ((-100, 1), (-101, 0), (-99, 1)):
        out = bare([100], [False], bias_q).classify(window)
        assert out.dtype == np.uint8 and out.tolist() == [edge]
