"""The bit-parallel truth-table evaluation equals the per-pixel look-up and the direct classifier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.geo.synthetic import SyntheticTileSpec, render_synthetic_pair
from harness.vision.bitplanes import (
    FIRST_STEP,
    apply_truth_table_above,
    apply_truth_table_packed,
    compile_truth_table,
)
from harness.vision.edges import make_detector
from harness.vision.edges.base import WindowDetector
from harness.vision.preprocess import binarise, otsu_threshold, to_gray
from harness.vision.windows import (
    N_PATTERNS,
    all_patterns,
    apply_truth_table,
    classify_directly,
    fast_pattern_indices,
    pattern_index,
)

SIZES = [(3, 3), (3, 4), (3, 64), (3, 65), (3, 130), (4, 3), (130, 3), (5, 6), (8, 8), (64, 64), (63, 127),
         (65, 192), (240, 320), (129, 200)]  # fmt: skip


def _shipped_table() -> np.ndarray:
    detector = make_detector("svr-float")
    assert isinstance(detector, WindowDetector)
    return detector.truth_table


def _tables() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(15)
    tables = {
        "shipped": _shipped_table(),
        "zero": np.zeros(N_PATTERNS, np.uint8),
        "one": np.ones(N_PATTERNS, np.uint8),
        "sparse": (rng.random(N_PATTERNS) < 0.05).astype(np.uint8),
        "dense": (rng.random(N_PATTERNS) < 0.95).astype(np.uint8),
        "centre": (all_patterns()[:, 4] == 1).astype(np.uint8),  # one bare plane
        "not-corner": (all_patterns()[:, 8] == 0).astype(np.uint8),  # one complemented plane
    }
    for seed in range(4):
        tables[f"random-{seed}"] = np.random.default_rng(seed).integers(0, 2, N_PATTERNS).astype(np.uint8)
    return tables


TABLES = _tables()


@pytest.mark.parametrize("name", list(TABLES))
def test_every_pattern_gives_its_table_entry(name: str) -> None:
    table = TABLES[name]
    windows = all_patterns()
    for index in range(N_PATTERNS):
        edges = apply_truth_table_packed(windows[index].reshape(3, 3), table)
        assert edges.dtype == np.uint8 and edges.shape == (3, 3)
        assert edges[1, 1] == table[index], f"pattern {index}"
        assert edges.sum() == table[index]  # the border is 0
    # all 512 windows side by side in one image: 3-pixel tiles every 4 pixels, columns of 32
    image = np.zeros((16 * 4, 32 * 4), np.uint8)
    for index, window in enumerate(windows):
        r, c = divmod(index, 32)
        image[4 * r : 4 * r + 3, 4 * c : 4 * c + 3] = window.reshape(3, 3)
    edges = apply_truth_table_packed(image, table)
    assert np.array_equal(edges, apply_truth_table(image, table))
    centres = edges[1::4, 1::4].reshape(-1)
    assert np.array_equal(centres, table)


@pytest.mark.parametrize("name", list(TABLES))
@pytest.mark.parametrize("shape", SIZES, ids=[f"{h}x{w}" for h, w in SIZES])
def test_random_images_match_the_reference(name: str, shape: tuple[int, int]) -> None:
    table = TABLES[name]
    rng = np.random.default_rng(shape[0] * 1000 + shape[1])
    for density in (0.1, 0.5, 0.9):
        binary = (rng.random(shape) < density).astype(np.uint8)
        fast = apply_truth_table_packed(binary, table)
        reference = apply_truth_table(binary, table)
        assert fast.dtype == reference.dtype and fast.shape == reference.shape
        assert np.array_equal(fast, reference)
    direct = classify_directly(binary, lambda w: table[pattern_index(w)])
    assert np.array_equal(fast, direct)


def test_tiny_and_unusual_inputs() -> None:
    table = TABLES["random-0"]
    for shape in ((1, 1), (2, 2), (2, 70), (70, 2), (1, 64)):
        binary = np.ones(shape, np.uint8)
        assert np.array_equal(apply_truth_table_packed(binary, table), apply_truth_table(binary, table))
    rng = np.random.default_rng(3)
    binary = rng.integers(0, 2, (67, 300)).astype(np.uint8)
    expected = apply_truth_table(binary, table)
    assert np.array_equal(apply_truth_table_packed(binary.astype(bool), table), expected)
    strided = np.zeros((67, 600), np.uint8)
    strided[:, ::2] = binary
    assert np.array_equal(apply_truth_table_packed(strided[:, ::2], table), expected)
    assert np.array_equal(apply_truth_table_packed(binary, table.astype(bool)), expected)
    assert np.array_equal(apply_truth_table_packed(binary, table.astype(np.int64)), expected)


def test_any_nonzero_value_is_one_in_every_dtype() -> None:
    """Binary images of other dtypes are read as nonzero = 1: int64 with 2 and -1, float64 with 0.5."""
    table = TABLES["random-3"]
    rng = np.random.default_rng(12)
    binary = rng.integers(0, 2, (23, 70)).astype(np.uint8)
    expected = apply_truth_table(binary, table)
    scaled = binary.astype(np.int64) * rng.choice([2, -1, 7], binary.shape)
    np.testing.assert_array_equal(apply_truth_table_packed(scaled, table), expected)
    np.testing.assert_array_equal(apply_truth_table_packed(binary * 0.5, table), expected)


def test_table_contract_is_enforced() -> None:
    with pytest.raises(ValueError, match="512 entries"):
        apply_truth_table_packed(np.zeros((4, 4), np.uint8), np.zeros(256, np.uint8))
    with pytest.raises(ValueError, match="only 0 and 1"):
        compile_truth_table(np.full(N_PATTERNS, 2, np.uint8))
    with pytest.raises(ValueError, match=r"512 entries, got shape \(256,\)"):
        compile_truth_table(np.zeros(256, np.uint8))
    table = TABLES["shipped"]
    with pytest.raises(ValueError, match="2-D uint8"):
        apply_truth_table_above(np.zeros((4, 4), np.float32), 0, table)
    with pytest.raises(ValueError, match=r"0\.\.255, got 256"):
        apply_truth_table_above(np.zeros((4, 4), np.uint8), 256, table)


def test_shipped_table_compiles_to_a_short_program() -> None:
    program = compile_truth_table(_shipped_table())
    assert program.n_operations <= 30
    assert compile_truth_table(_shipped_table()) is program  # cached by the table's bytes


def test_detectors_use_the_fast_path_exactly() -> None:
    spec = SyntheticTileSpec(math.radians(-23.2), math.radians(-45.9), 0.5, (333, 257), 7)
    gray = to_gray(render_synthetic_pair(spec)[0])
    binary = binarise(gray)
    assert np.array_equal(binary, (gray > otsu_threshold(gray)).astype(np.uint8))
    for name in ("svr-float", "svr-fixed"):
        detector = make_detector(name)
        assert isinstance(detector, WindowDetector)
        assert np.array_equal(detector.detect(gray), apply_truth_table(binary, detector.truth_table))
        mask = np.zeros_like(gray)
        mask[20:300, 30:200] = 1
        assert np.array_equal(detector.detect(gray, mask), detector.detect_directly(gray, mask))


# --- aimed at mutants that survived the tests above (make mutation) -------------------------------


def test_pattern_indices_pad_with_zeros_outside_the_image() -> None:
    """All ones, 4 x 4: inside, every window is pattern 511; at the top-left corner only window pixels
    (1..2, 1..2), bits 4, 5, 7, 8, lie on the image: 16 + 32 + 128 + 256 = 432 (reflection would give 511)."""
    idx = fast_pattern_indices(np.ones((4, 4), np.uint8))
    assert idx.dtype == np.uint16 and idx[1, 1] == idx[2, 2] == 511
    assert idx[0, 0] == 432 and idx[3, 3] == 1 + 2 + 8 + 16 and idx[0, 1] == 8 + 16 + 32 + 64 + 128 + 256


def test_scalar_paths_take_any_binary_dtype_and_give_uint8() -> None:
    table = TABLES["random-1"]
    binary = np.random.default_rng(8).integers(0, 2, (9, 13)).astype(np.uint8)
    expected = apply_truth_table(binary, table)
    assert expected.dtype == np.uint8
    for other in (binary.astype(bool), binary.astype(np.int64), binary.astype(np.float64)):
        np.testing.assert_array_equal(apply_truth_table(other, table), expected)
    direct = classify_directly(binary, lambda w: table[pattern_index(w)])
    assert direct.dtype == np.uint8
    np.testing.assert_array_equal(direct, expected)
    with pytest.raises(ValueError, match=r"a truth table has 512 entries, got shape \(256,\)"):
        apply_truth_table(binary, np.zeros(256, np.uint8))


def test_parity_is_a_chain_of_eight_xors() -> None:
    """Parity of the nine pixels: every diagram node is 'the next variable XOR the rest', one word XOR
    each, 8 in all; each step after the first reads the one before it, and the last is the result."""
    parity = (all_patterns().sum(axis=1) % 2).astype(np.uint8)
    program = compile_truth_table(parity)
    assert program.n_operations == 8 and all(op == "xor" for op, _, _ in program.steps)
    assert all(FIRST_STEP + i - 1 in (a, b) for i, (_, a, b) in enumerate(program.steps) if i)
    assert program.result == FIRST_STEP + 7
    binary = np.random.default_rng(9).integers(0, 2, (20, 70)).astype(np.uint8)
    np.testing.assert_array_equal(apply_truth_table_packed(binary, parity), apply_truth_table(binary, parity))


@pytest.mark.parametrize("value", [0, 1])
def test_constant_tables_compile_to_no_steps(value: int) -> None:
    program = compile_truth_table(np.full(N_PATTERNS, value, np.uint8))
    assert (program.steps, program.result, program.constant, program.n_operations) == ((), None, value, 0)


def test_packed_path_returns_uint8_for_every_size() -> None:
    table = TABLES["random-0"]
    for shape in ((2, 70), (70, 2), (5, 64), (5, 65)):
        out = apply_truth_table_packed(np.ones(shape, np.uint8), table)
        assert out.dtype == np.uint8 and out.shape == shape


@pytest.mark.parametrize("name", ["shipped", "random-2", "not-corner", "one"])
def test_table_on_gray_above_a_level_equals_the_table_on_the_thresholded_image(name: str) -> None:
    """apply_truth_table_above thresholds inside the packing: the same edges as thresholding first, at
    every level from 0 to 255 (255: no pixel is above it) and for widths with a partial last word."""
    table = TABLES[name]
    rng = np.random.default_rng(21)
    for shape in ((3, 3), (17, 64), (9, 129), (40, 333), (30, 1100)):
        gray = rng.integers(0, 256, shape, dtype=np.uint8)
        for level in (0, 1, 63, 127, 128, 200, 254, 255):
            expected = apply_truth_table((gray > level).astype(np.uint8), table)
            np.testing.assert_array_equal(apply_truth_table_above(gray, level, table), expected)
