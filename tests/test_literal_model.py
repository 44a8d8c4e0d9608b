"""The bit-true model of svm_literal: agreement with the float RBF decision, its formats, the write-port words."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.hw.literal_model import (
    ALPHA_FRAC_BITS,
    EXP_ADDR_BITS,
    LiteralModel,
    acc_bits,
    binary_codes,
    cycles_per_window,
    rbf_decision,
    window_words,
)
from harness.vision.svr import SvrModel, load_model
from harness.vision.windows import all_patterns

# Measured with the shipped model: 512 of 512 signs agree, largest |fixed - float| 0.0539 (the EXP
# table's 1/256 distance step dominates); with nine different widths 512 of 512, 0.0338.
DECISION_TOLERANCE = 0.06  # |acc_o / 2^12 - float decision|, decision units
SIGMA_SCALES = [0.7 + 0.1 * i for i in range(9)]  # per-dimension widths of the second model


@pytest.fixture(scope="module")
def model() -> SvrModel:
    return load_model()


def test_shipped_model_agrees_with_the_float_rbf_on_all_512_windows(model: SvrModel) -> None:
    literal = LiteralModel.from_model(model)
    patterns = all_patterns()
    fixed, exact = literal.decision(binary_codes(patterns)), model.decision(patterns)
    assert int(np.sum((fixed >= 0) == (exact >= 0))) == 512
    assert np.max(np.abs(fixed / 2.0**ALPHA_FRAC_BITS - exact)) < DECISION_TOLERANCE


def test_per_dimension_widths_follow_the_float_rbf(model: SvrModel) -> None:
    """Nine different sigmas: the fixed-point decision tracks the float one with the same widths, and
    the widths of reversed dimensions would change signs (43 of 512): each width must meet its own dimension."""
    sigmas = [s * k for s, k in zip(model.sigma, SIGMA_SCALES, strict=True)]
    literal = LiteralModel.from_model(model, sigmas)
    assert len(set(literal.widths.tolist())) == 9
    patterns = all_patterns()
    fixed, exact = literal.decision(binary_codes(patterns)), rbf_decision(model, patterns, sigmas)
    assert int(np.sum((fixed >= 0) == (exact >= 0))) == 512
    assert np.max(np.abs(fixed / 2.0**ALPHA_FRAC_BITS - exact)) < DECISION_TOLERANCE
    reversed_exact = rbf_decision(model, patterns, sigmas[::-1])
    assert int(np.sum((reversed_exact >= 0) != (fixed >= 0))) > 0


def test_rbf_decision_with_equal_widths_is_the_model_decision(model: SvrModel) -> None:
    np.testing.assert_allclose(rbf_decision(model, all_patterns()), model.decision(all_patterns()), atol=1e-12)


def test_neuron_saturates_the_difference_and_keeps_the_square_in_18_bits(model: SvrModel) -> None:
    """x = 1.0 and sv = -2.0 differ by 3.0, beyond UQ1.16: |d| saturates to 2^17 - 1, square >> 16."""
    literal = LiteralModel.from_model(model)
    one_sv = dataclasses.replace(
        literal,
        support_vectors=np.full((1, 9), -(1 << 17), dtype=np.int64),
        widths=np.array([1 << 13] + [0] * 8, dtype=np.int64),  # w_0 = 1.0, others 0
        alpha_mag=literal.alpha_mag[:1],
        alpha_negative=literal.alpha_negative[:1],
    )
    codes = np.zeros((1, 9), dtype=np.int64)
    codes[0, 0] = 1 << 16
    square = ((1 << 17) - 1) ** 2 >> 16
    assert one_sv.distances(codes).tolist() == [[square]]


def test_exp_index_rounds_to_a_256th_and_clamps(model: SvrModel) -> None:
    literal = LiteralModel.from_model(model)
    distances = np.array([0, 127, 128, 383, 384, 16 << 16, 1 << 25])
    assert literal.exp_index(distances).tolist() == [0, 0, 1, 1, 2, 4095, 4095]
    assert literal.exp_lut[0] == (1 << 17) - 1 and literal.exp_lut[256] == round(np.exp(-1.0) * 2**17)
    assert len(literal.exp_lut) == 1 << EXP_ADDR_BITS


def test_formats_refuse_values_that_do_not_fit(model: SvrModel) -> None:
    with pytest.raises(ValueError, match="alphas"):
        LiteralModel.from_model(dataclasses.replace(model, dual_coef=model.dual_coef * 4.0))
    with pytest.raises(ValueError, match="kernel widths"):
        LiteralModel.from_model(model, sigmas=[1.0] * 8)
    with pytest.raises(ValueError, match="width factors"):
        LiteralModel.from_model(model, sigmas=[0.1] * 9)  # w = 50 > UQ4.13
    with pytest.raises(ValueError, match="bias"):
        LiteralModel.from_model(dataclasses.replace(model, intercept=40.0))


def test_write_port_words(model: SvrModel) -> None:
    """The address map of the entity header: SV words at 16 j + k, alphas, EXP, widths, bias, last SV."""
    literal = LiteralModel.from_model(model)
    words = dict(literal.writes(max_sv=64))
    n = literal.n_sv
    assert len(words) == 9 * n + n + (1 << EXP_ADDR_BITS) + 9 + 2
    j = int(np.flatnonzero(literal.support_vectors[:, 4])[0])
    assert words[16 * j + 4] == 1 << 16 and words[16 * j] == int(literal.support_vectors[j, 0])
    neg = int(np.flatnonzero(literal.alpha_negative)[0])
    assert words[1 << 14 | neg] == 1 << 17 | int(literal.alpha_mag[neg])
    assert words[2 << 14 | 256] == literal.exp_lut[256]
    assert [words[3 << 14 | k] for k in range(9)] == literal.widths.tolist()
    assert words[3 << 14 | 9] == literal.bias_q & 0x3FFFF
    assert words[3 << 14 | 10] == n - 1
    with pytest.raises(ValueError, match="do not fit"):
        literal.writes(max_sv=n - 1)


def test_window_words_pack_pixel_k_at_bit_18k() -> None:
    codes = np.zeros((2, 9), dtype=np.int64)
    codes[0, 8] = 1 << 16
    codes[1, 0] = -1
    assert window_words(codes) == [(1 << 16) << 144, (1 << 18) - 1]
    assert (binary_codes(all_patterns()[[1]]) == np.array([[1 << 16] + [0] * 8])).all()


def test_cycles_and_accumulator_width() -> None:
    assert [cycles_per_window(58, n) for n in (1, 3, 9)] == [531, 183, 67]
    assert acc_bits(128) == 26 and acc_bits(1) == 19 and acc_bits(129) == 27
