"""Bit-parallel evaluation of a 3x3 truth table: 64 pixels per machine word.

The binary image (pixel > level) is packed row by row into little-endian uint64 words
(:mod:`harness.vision.bitpack`: pixel ``c`` of a row is bit ``c % 64`` of word ``c // 64``; every
row padded to whole words). The nine window bit-planes are then cheap: the left and right
neighbours are the packed image shifted by one bit (with the carry from the adjacent word), the rows
above and below are the same words one row earlier or later. The table's Boolean function is
compiled once (cached by the table's bytes) into a reduced ordered decision diagram whose variable
order is searched for the fewest word operations; each node is at most three AND/OR/XOR operations
on whole words. That straight-line program is then written out as the body of a numba loop over the
words (:func:`kernel_source`), so the planes and every intermediate stay in registers and LLVM
vectorises the loop (several words per instruction); the module is kept in the cache folder with
numba's machine code beside it, so each table compiles once per machine. The result is masked to the
interior (the border is 0, as in :func:`harness.vision.windows.apply_truth_table`) and unpacked.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from harness.geo.source import cache_dir
from harness.vision.bitpack import WORD_BITS, pack_rows_above, unpack_rows
from harness.vision.windows import N_PATTERNS

__all__ = ["WordProgram", "compile_truth_table", "apply_truth_table_packed", "apply_truth_table_above"]

N_VARS = 9
# operands of a program: 0..8 the window bit-planes x_k, 9..17 their complements, 18.. step results
NOT = N_VARS
FIRST_STEP = 2 * N_VARS
Op = Literal["and", "or", "xor"]
_OPERATORS = {"and": "&", "or": "|", "xor": "^"}


@dataclass(frozen=True)
class WordProgram:
    """A truth table as a straight-line program of word operations on the nine bit-planes.

    ``steps[i] = (op, a, b)`` computes operand ``FIRST_STEP + i``; ``result`` is the operand that
    holds the function, or None when the function is the constant ``constant`` (0 or 1).
    """

    steps: tuple[tuple[Op, int, int], ...]
    result: int | None
    constant: int
    order: tuple[int, ...]  # decision-diagram variable order, top first
    complemented_columns: frozenset[int]  # window columns (0..2) whose complemented planes are read

    @property
    def n_operations(self) -> int:
        """Word operations per evaluation: the steps plus one inversion per complemented column."""
        return len(self.steps) + len(self.complemented_columns)


def _build(table: np.ndarray, order: tuple[int, ...]) -> WordProgram:
    """The reduced ordered decision diagram of ``table`` with variable ``order`` (top first), as a
    word program. Subfunctions are Python ints holding their truth tables (bit ``i`` = entry ``i``
    over the remaining variables, the top one the most significant index bit)."""
    # axis a of the (2,)*9 reshape is variable 8 - a; put order[0] first (most significant index bit)
    bits = table.reshape((2,) * N_VARS).transpose([N_VARS - 1 - v for v in order]).ravel()
    f = int.from_bytes(np.packbits(bits, bitorder="little").tobytes(), "little")
    steps: list[tuple[Op, int, int]] = []
    memo: dict[tuple[int, int], int] = {}

    def emit(op: Op, a: int, b: int) -> int:
        steps.append((op, a, b))
        return FIRST_STEP + len(steps) - 1

    def node(level: int, f: int) -> int:
        """Operand holding ``f`` (not constant) over the variables ``order[level:]``."""
        if (level, f) in memo:
            return memo[level, f]
        half = 1 << (N_VARS - level - 1)  # entries of each cofactor
        full = (1 << half) - 1
        lo, hi = f & full, f >> half
        x, not_x = order[level], NOT + order[level]
        if lo == hi:
            operand = node(level + 1, lo)
        elif (lo, hi) in ((0, full), (full, 0)):
            operand = x if lo == 0 else not_x
        elif lo == 0 or hi == 0:
            operand = emit("and", node(level + 1, hi | lo), x if lo == 0 else not_x)
        elif lo == full or hi == full:
            operand = emit("or", node(level + 1, hi & lo), not_x if lo == full else x)
        elif hi == lo ^ full:
            operand = emit("xor", node(level + 1, lo), x)
        elif hi & ~lo == 0:  # hi implies lo: lo & (hi | ~x)
            operand = emit("and", node(level + 1, lo), emit("or", node(level + 1, hi), not_x))
        elif lo & ~hi == 0:  # lo implies hi: lo | (hi & x)
            operand = emit("or", node(level + 1, lo), emit("and", node(level + 1, hi), x))
        else:  # lo ^ ((lo ^ hi) & x)
            low = node(level + 1, lo)
            operand = emit("xor", low, emit("and", emit("xor", low, node(level + 1, hi)), x))
        memo[level, f] = operand
        return operand

    if f in (0, (1 << N_PATTERNS) - 1):
        return WordProgram((), None, int(f != 0), order, frozenset())
    result = node(0, f)
    assert not steps or result == FIRST_STEP + len(steps) - 1, "the root is the last step"
    reads = [o for _, a, b in steps for o in (a, b)] + [result]
    complemented = frozenset((o - NOT) % 3 for o in reads if NOT <= o < FIRST_STEP)
    return WordProgram(tuple(steps), result, 0, order, complemented)


@functools.lru_cache(maxsize=256)
def _compile(table_bytes: bytes, dtype: str) -> WordProgram:
    table = np.frombuffer(table_bytes, dtype)
    if not np.isin(table, (0, 1)).all():
        raise ValueError("a truth table holds only 0 and 1")
    table = table.astype(np.uint8)
    best = _build(table, tuple(range(N_VARS)))
    improved = True
    while improved:  # move one variable to another level while that saves operations
        improved = False
        for i in range(N_VARS):
            var, rest = best.order[i : i + 1], best.order[:i] + best.order[i + 1 :]
            for j in range(N_VARS):
                candidate = _build(table, rest[:j] + var + rest[j:])
                if candidate.n_operations < best.n_operations:
                    best, improved = candidate, True
    return best


def compile_truth_table(table: np.ndarray) -> WordProgram:
    """The word program of a 512-entry {0, 1} truth table (searched once, cached by the table's bytes)."""
    if table.shape != (N_PATTERNS,):
        raise ValueError(f"a truth table has {N_PATTERNS} entries, got shape {table.shape}")
    return _compile(np.ascontiguousarray(table).tobytes(), table.dtype.str)


def _operand(o: int) -> str:
    """Source text of operand ``o``: plane ``l``/``c``/``r`` (window column) of window row 0..2, its
    complement, or a step's result."""
    if o < FIRST_STEP:
        k = o % NOT
        plane = f"{'lcr'[k % 3]}{k // 3}"
        return plane if o < NOT else f"(~{plane})"
    return f"t{o}"


def kernel_source(program: WordProgram) -> str:
    """A Python module whose numba function ``evaluate(padded, row_words, mask, out)`` runs ``program``:
    ``padded`` holds the packed rows (H * row_words words) with one zero word before and after,
    ``out`` the flat packed rows 1..H-2, each word the program on its nine planes AND ``mask``."""
    steps = [f"        t{FIRST_STEP + i} = {_operand(a)} {_OPERATORS[op]} {_operand(b)}"
             for i, (op, a, b) in enumerate(program.steps)]  # fmt: skip
    constant = "ALL" if program.constant else "NONE"
    result = constant if program.result is None else _operand(program.result)
    lines = [
        '"""Written by harness.vision.bitplanes.kernel_source for one truth table; compiled by numba."""',
        "import numba",
        "import numpy as np",
        "",
        f"ONE, TOP, ALL, NONE = np.uint64(1), np.uint64({WORD_BITS - 1}), ~np.uint64(0), np.uint64(0)",
        f"ORDER = {program.order}  # decision-diagram variable order, top first",
        "",
        "",
        "@numba.njit(cache=True, boundscheck=False)",
        "def evaluate(padded, row_words, mask, out):",
        "    n = out.size",
        # window rows 0, 1, 2 of output word i: words i, i + row_words, i + 2 row_words of the image,
        # at index i + 1 of these views (the neighbours at i and i + 2; the outer ones are the zeros)
        *(f"    w{r} = padded[{r} * row_words : {r} * row_words + n + 2]" for r in range(3)),
        "    for i in range(n):",
        *(
            line
            for r in range(3)
            for line in (
                f"        c{r} = w{r}[i + 1]",
                f"        l{r} = (c{r} << ONE) | (w{r}[i] >> TOP)",  # bit p: pixel p - 1
                f"        r{r} = (c{r} >> ONE) | (w{r}[i + 2] << TOP)",  # bit p: pixel p + 1
            )
        ),  # fmt: skip
        *steps,
        f"        out[i] = {result} & mask[i]",
        "",
    ]
    return "\n".join(lines)


Kernel = Callable[[np.ndarray, int, np.ndarray, np.ndarray], None]


@functools.lru_cache(maxsize=64)
def _kernel(table_bytes: bytes, dtype: str) -> Kernel:
    """The compiled ``evaluate`` of the table's program. The module is written once to the cache
    folder (``kernels/``, named by its content's hash) so that numba keeps the machine code beside
    it: a table is compiled once per machine, not once per process."""
    source = kernel_source(_compile(table_bytes, dtype))
    digest = hashlib.sha256(source.encode()).hexdigest()[:20]
    path = cache_dir() / "kernels" / f"truth_table_{digest}.py"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_suffix(f".{os.getpid()}.tmp")
        partial.write_text(source)
        partial.replace(path)
    spec = importlib.util.spec_from_file_location(f"harness_truth_table_{digest}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # numba's cached machine code finds its module by name
    spec.loader.exec_module(module)
    return module.evaluate


@functools.lru_cache(maxsize=64)
def _interior_mask(height: int, width: int, row_words: int) -> np.ndarray:
    """Packed rows 1..height-2, flat ((height-2) * row_words,) uint64, with the bits of columns 1..width-2 set."""
    bits = np.zeros(row_words * WORD_BITS, np.uint8)
    bits[1 : width - 1] = 1
    return np.tile(np.packbits(bits, bitorder="little").view(np.uint64), height - 2)


def apply_truth_table_above(image: np.ndarray, level: int, table: np.ndarray) -> np.ndarray:
    """Edge image (H, W) uint8 in {0, 1}: ``table`` applied to the binary image ``image > level``.

    ``image`` (H, W) uint8, ``level`` 0..255; equal to
    ``apply_truth_table((image > level).astype(np.uint8), table)`` without forming the binary image:
    64 pixels per word operation.
    """
    if table.shape != (N_PATTERNS,):
        raise ValueError(f"a truth table has {N_PATTERNS} entries, got shape {table.shape}")
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(f"the table is applied to a 2-D uint8 image, got {image.dtype} {image.shape}")
    if not 0 <= level <= 255:
        raise ValueError(f"a level of uint8 pixels is 0..255, got {level}")
    kernel = _kernel(np.ascontiguousarray(table).tobytes(), table.dtype.str)
    h, w = image.shape
    if h < 3 or w < 3:
        return np.zeros((h, w), np.uint8)
    row_words = -(-w // WORD_BITS)
    padded = np.empty(h * row_words + 2, np.uint64)
    padded[0] = padded[-1] = 0
    pack_rows_above(np.ascontiguousarray(image), int(level), padded[1:-1].reshape(h, row_words))
    words = np.empty((h, row_words), np.uint64)
    words[0] = words[-1] = 0
    kernel(padded, row_words, _interior_mask(h, w, row_words), words[1:-1].reshape(-1))
    edges = np.empty((h, w), np.uint8)
    unpack_rows(words, edges)
    return edges


def apply_truth_table_packed(binary: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Edge image (H, W) uint8 in {0, 1}, identical to :func:`harness.vision.windows.apply_truth_table`.

    ``binary`` (H, W) is read as nonzero = 1; the table is evaluated 64 pixels per word operation.
    """
    if binary.dtype == np.bool_:
        binary = binary.view(np.uint8)
    elif binary.dtype != np.uint8:
        binary = (binary != 0).view(np.uint8)
    return apply_truth_table_above(binary, 0, table)
