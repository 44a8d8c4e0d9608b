"""Bytes to bits and back: the vector packing equals numpy's packbits / unpackbits exactly."""

from __future__ import annotations

import numpy as np
import pytest
from numba.core.errors import TypingError

from harness.vision.bitpack import pack_rows_above, unpack_rows


def _unpacked(words: np.ndarray, width: int) -> np.ndarray:
    out = np.full((words.shape[0], width), 7, np.uint8)  # every byte must be written
    unpack_rows(words, out)
    return out


def _reference_words(image: np.ndarray, level: int) -> np.ndarray:
    h, w = image.shape
    row_words = -(-w // 64)
    padded = np.zeros((h, row_words * 8), np.uint8)
    padded[:, : -(-w // 8)] = np.packbits(image > level, axis=1, bitorder="little")
    return padded.view(np.uint64)


def test_every_byte_against_every_level() -> None:
    """All 256 byte values side by side in one row (four whole words), at each of the 256 levels."""
    row = np.arange(256, dtype=np.uint8)[None, :]
    words = np.empty((1, 4), np.uint64)
    for level in range(256):
        pack_rows_above(row, level, words)
        np.testing.assert_array_equal(words, _reference_words(row, level), err_msg=f"level {level}")
    assert not words.any()  # level 255: nothing is above it


@pytest.mark.parametrize("width", [1, 7, 63, 64, 65, 127, 128, 200, 320, 333, 512])
def test_rows_with_and_without_a_partial_word_round_trip(width: int) -> None:
    rng = np.random.default_rng(width)
    image = rng.integers(0, 256, (5, width), dtype=np.uint8)
    words = np.full((5, -(-width // 64)), np.uint64(0xFFFF_FFFF_FFFF_FFFF))  # every bit must be written
    pack_rows_above(image, 99, words)
    np.testing.assert_array_equal(words, _reference_words(image, 99))
    np.testing.assert_array_equal(_unpacked(words, width), (image > 99).astype(np.uint8))


def test_unpack_ignores_bits_past_the_width_and_gives_zero_or_one() -> None:
    words = np.full((2, 2), np.uint64(0xFFFF_FFFF_FFFF_FFFF))
    assert (_unpacked(words, 70) == 1).all()


def test_only_contiguous_byte_rows_compile() -> None:
    """The vector load reads 64 bytes: an int16 image, or rows that are not contiguous, are refused
    at compile time rather than read wrongly."""
    with pytest.raises(TypingError):
        pack_rows_above(np.zeros((4, 64), np.int16), 0, np.zeros((4, 1), np.uint64))
    with pytest.raises(TypingError):
        pack_rows_above(np.zeros((4, 128), np.uint8)[:, ::2], 0, np.zeros((4, 1), np.uint64))
