"""Bytes to bits and back, 64 pixels at a time: the packing around :mod:`harness.vision.bitplanes`.

A row of uint8 pixels becomes little-endian uint64 words (pixel ``c`` is bit ``c % 64`` of word
``c // 64``), with bit = pixel > ``level``; the reverse writes one byte (0 or 1) per bit. Both are
numba functions (callable from Python and from other compiled code), and each whole 64-pixel chunk
is one LLVM vector operation (a 64-lane byte compare whose lane mask is the word; a 64-lane zero
extension of the word's bits), which LLVM lowers to the machine's widest byte-compare and mask
instructions (AVX-512BW or AVX2 here). The pixels of a row past its last whole chunk are done one by
one. Both take uint8 rows only (anything else fails to compile: the vector load reads bytes).
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["WORD_BITS", "pack_rows_above", "unpack_rows"]

WORD_BITS = 64
_BYTES = ir.VectorType(ir.IntType(8), WORD_BITS)
_LANES = ir.VectorType(ir.IntType(1), WORD_BITS)


def _is_byte_row(row: types.Type) -> bool:
    return isinstance(row, types.Array) and row.dtype == types.uint8 and row.ndim == 1 and row.layout == "C"


def _chunk_pointer(context, builder, signature, args):
    """The ``<64 x i8>*`` at ``row[start]`` (the intrinsics' first two arguments)."""
    data = context.make_array(signature.args[0])(context, builder, args[0]).data
    return builder.bitcast(builder.gep(data, [args[1]]), _BYTES.as_pointer())


@intrinsic
def _chunk_above(typingctx, row, start, level):
    """uint64 whose bit k is ``row[start + k] > level``, for k in 0..63 (one vector compare)."""
    if not _is_byte_row(row):
        return None

    def codegen(context, builder, signature, args):
        chunk = builder.load(_chunk_pointer(context, builder, signature, args), align=1)
        undefined = ir.Constant(_BYTES, ir.Undefined)
        lane0 = builder.insert_element(undefined, builder.trunc(args[2], ir.IntType(8)), ir.Constant(ir.IntType(32), 0))
        splat = builder.shuffle_vector(
            lane0, undefined, ir.Constant(ir.VectorType(ir.IntType(32), WORD_BITS), [0] * WORD_BITS)
        )
        return builder.bitcast(builder.icmp_unsigned(">", chunk, splat), ir.IntType(64))

    return types.uint64(row, start, level), codegen


@intrinsic
def _store_chunk(typingctx, row, start, word):
    """``row[start + k] = bit k of word`` (0 or 1), for k in 0..63 (one vector zero extension)."""
    if not _is_byte_row(row):
        return None

    def codegen(context, builder, signature, args):
        target = _chunk_pointer(context, builder, signature, args)
        builder.store(builder.zext(builder.bitcast(args[2], _LANES), _BYTES), target, align=1)
        return context.get_dummy_value()

    return types.void(row, start, word), codegen


@numba.njit(cache=True, boundscheck=False)
def pack_rows_above(image: np.ndarray, level: int, words: np.ndarray) -> None:
    """Write into ``words`` (H, ceil(W / 64)) uint64 the bits ``image > level`` of ``image`` (H, W)
    uint8, C-contiguous. ``level`` in 0..255 (255: no pixel is above it); bits past column W - 1 are 0."""
    h, w = image.shape
    whole = w // WORD_BITS
    for r in range(h):
        row = image[r]
        for j in range(whole):
            words[r, j] = _chunk_above(row, j * WORD_BITS, level)  # type: ignore[call-arg]
        if whole < words.shape[1]:
            word = np.uint64(0)
            for c in range(whole * WORD_BITS, w):
                if row[c] > level:
                    word |= np.uint64(1) << np.uint64(c - whole * WORD_BITS)
            words[r, whole] = word


@numba.njit(cache=True, boundscheck=False)
def unpack_rows(words: np.ndarray, out: np.ndarray) -> None:
    """Write into ``out`` (H, W) uint8, C-contiguous, bit ``c`` of packed rows ``words``
    (H, ceil(W / 64)) uint64 as 0 or 1 (bits past column W - 1 are not read)."""
    h, w = out.shape
    whole = w // WORD_BITS
    for r in range(h):
        row = out[r]
        for j in range(whole):
            _store_chunk(row, j * WORD_BITS, words[r, j])  # type: ignore[call-arg]
        if whole < words.shape[1]:
            word = words[r, whole]
            for c in range(whole * WORD_BITS, w):
                row[c] = (word >> np.uint64(c - whole * WORD_BITS)) & np.uint64(1)
