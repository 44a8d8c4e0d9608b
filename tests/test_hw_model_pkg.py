"""hdl/generated/svm_model_pkg.vhd agrees with the shipped model JSON: same text as a fresh generation, and
every constant parsed back equals the fixed-point model's."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.hw import vhdl_model
from harness.hw.literal_model import LiteralModel
from harness.hw.vhdl_model import (
    LITERAL_PACKAGE_PATH,
    MODEL_PACKAGE_PATH,
    hdl_sources,
    render_model_package,
    write_model_package,
)
from harness.vision.fixedpoint import FixedPointModel
from harness.vision.svr import DEFAULT_MODEL_PATH, load_model
from harness.vision.windows import all_patterns

REGENERATE = 'python -c "from harness.hw.vhdl_model import write_model_package; write_model_package()"'


@pytest.fixture(scope="module")
def fixed() -> FixedPointModel:
    return FixedPointModel.from_model(load_model())


@pytest.fixture(scope="module")
def committed() -> str:
    return MODEL_PACKAGE_PATH.read_text(encoding="utf-8")


def _body(text: str, name: str) -> str:
    """The value expression of ``constant name : ... := <value>;``."""
    match = re.search(rf"constant {name}\s*:[^;]*?:=\s*(.*?);[ \t]*(?:--[^\n]*)?\n", text, re.DOTALL)
    assert match, f"constant {name} not found"
    return match.group(1)


def _scalar(text: str, name: str) -> int:
    return int(_body(text, name))


def _numbers(text: str, name: str) -> np.ndarray:
    return np.array([int(v) for v in re.findall(r"to_(?:un)?signed\((-?\d+), \w+\)", _body(text, name))])


def _bits(text: str, name: str) -> np.ndarray:
    """A std_logic_vector (0 to n - 1) literal, possibly concatenated over lines, index order."""
    return np.array([int(b) for b in "".join(re.findall(r'"([01]+)"', _body(text, name)))], dtype=np.uint8)


def parse_package(text: str) -> dict[str, Any]:
    """The constants of a model package, as numbers and arrays."""
    windows = re.findall(r'"([01]{9})"', _body(text, "SUPPORT_VECTORS_c"))
    return {
        "model_hash": re.search(r'MODEL_HASH_c\s*: string\s*:= "(\w+)"', text).group(1),  # type: ignore[union-attr]
        "n_sv": _scalar(text, "N_SV_c"),
        "alpha_int_bits": _scalar(text, "ALPHA_INT_BITS_c"),
        "acc_bits": _scalar(text, "ACC_BITS_c"),
        # bit 8 is written first: reverse to get dimension k at column k
        "support_vectors": np.array([[int(b) for b in w[::-1]] for w in windows], dtype=np.uint8),
        "alpha_mag": _numbers(text, "ALPHA_MAG_c"),
        "alpha_negative": _bits(text, "ALPHA_NEG_c").astype(bool),
        "exp_lut": _numbers(text, "EXP_LUT_c"),
        "bias_q": int(_numbers(text, "BIAS_c")[0]),
        "edge_rom": _bits(text, "EDGE_ROM_c"),
        "decision_rom": _numbers(text, "DECISION_ROM_c"),
    }


def test_committed_package_is_the_generated_one(fixed: FixedPointModel, committed: str) -> None:
    assert committed == render_model_package(fixed), f"{MODEL_PACKAGE_PATH} is stale: regenerate with {REGENERATE}"
    assert committed.startswith(f"-- Generated from model {fixed.model_hash} by harness/hw/vhdl_model.py; do not edit.")


def test_constants_parse_back_to_the_model(fixed: FixedPointModel, committed: str) -> None:
    parsed = parse_package(committed)
    patterns = all_patterns()
    assert parsed["model_hash"] == fixed.model_hash == load_model().model_hash()
    assert (parsed["n_sv"], parsed["alpha_int_bits"], parsed["acc_bits"], parsed["bias_q"]) == (
        fixed.n_sv,
        fixed.alpha_int_bits,
        fixed.acc_bits,
        fixed.bias_q,
    )
    np.testing.assert_array_equal(parsed["support_vectors"], fixed.support_vectors)
    np.testing.assert_array_equal(parsed["alpha_mag"], fixed.alpha_mag)
    np.testing.assert_array_equal(parsed["alpha_negative"], fixed.alpha_negative)
    np.testing.assert_array_equal(parsed["exp_lut"], fixed.exp_lut)
    np.testing.assert_array_equal(parsed["edge_rom"], fixed.classify(patterns))
    np.testing.assert_array_equal(parsed["decision_rom"], fixed.decision(patterns))


def test_a_different_model_gives_a_different_package(fixed: FixedPointModel, committed: str) -> None:
    """The comparison above would fail after retraining: other constants, other hash."""
    model = load_model()
    coef = model.dual_coef.copy()
    coef[np.argmax(np.abs(coef))] *= 0.5
    other = FixedPointModel.from_model(dataclasses.replace(model, dual_coef=coef))
    text = render_model_package(other)
    assert text != committed
    parsed = parse_package(text)
    assert parsed["model_hash"] == other.model_hash != fixed.model_hash
    assert not np.array_equal(parsed["alpha_mag"], fixed.alpha_mag)


def test_write_model_package(tmp_path: Path, committed: str) -> None:
    out = write_model_package(DEFAULT_MODEL_PATH, tmp_path / "pkg" / "svm_model_pkg.vhd")
    assert out.read_text(encoding="utf-8") == committed
    literal = out.with_name(LITERAL_PACKAGE_PATH.name).read_text(encoding="utf-8")
    assert literal == LITERAL_PACKAGE_PATH.read_text(encoding="utf-8"), f"{LITERAL_PACKAGE_PATH} is stale: {REGENERATE}"


def test_literal_package_holds_the_write_port_words() -> None:
    """svm_literal_model_pkg parses back to LiteralModel.port_words, the words the port would be written."""
    literal = LiteralModel.from_model(load_model())
    text = LITERAL_PACKAGE_PATH.read_text(encoding="utf-8")
    assert f'LIT_MODEL_HASH_c : string  := "{literal.model_hash}"' in text and _scalar(text, "LIT_N_SV_c") == 58
    for name, words in literal.port_words().items():
        parsed = [int(v, 16) for v in re.findall(r'18x"([0-9A-F]{5})"', _body(text, f"LIT_{name.upper()}_c"))]
        assert parsed == words, name


def test_overflowing_decision_is_refused(fixed: FixedPointModel) -> None:
    too_big = dataclasses.replace(fixed, bias_q=(1 << (fixed.acc_bits - 1)) - 1)
    with pytest.raises(ValueError, match="exceeds"):
        render_model_package(too_big)


def test_file_list_is_in_compile_order() -> None:
    sources = hdl_sources()
    assert sources[0] == MODEL_PACKAGE_PATH
    assert all(p.is_file() and p.suffix == ".vhd" for p in sources)
    assert [p.name for p in sources][-1] == "edge_stream.vhd"  # instantiates the two classifiers


def test_cosim_cache_key_changes_with_the_quantisation_not_only_the_model() -> None:
    """A stale table was once served after a quantisation change (same model hash): the key must cover
    the quantised constants themselves, and be stable otherwise."""
    from harness.hw.cosim import cache_key

    fixed = FixedPointModel.from_model(load_model())
    assert cache_key(fixed) == cache_key(FixedPointModel.from_model(load_model()))
    floored_lut = dataclasses.replace(fixed, exp_lut=fixed.exp_lut - 1)
    other_alpha = dataclasses.replace(fixed, alpha_mag=fixed.alpha_mag + 1)
    assert floored_lut.model_hash == fixed.model_hash
    keys = {cache_key(fixed), cache_key(floored_lut), cache_key(other_alpha)}
    assert len(keys) == 3


# --- aimed at mutants that survived the tests above (make mutation) -------------------------------


def _flat(alpha_mag: int, negative: bool, bias_q: int) -> FixedPointModel:
    """One support vector, EXP = 2^17 at every distance: every window's decision is +-alpha_mag + bias_q."""
    return FixedPointModel(
        np.zeros((1, 9), np.uint8), np.array([alpha_mag]), np.array([negative]), np.full(10, 1 << 17), bias_q, 0, 19,
        "0" * 64,
    )  # fmt: skip


def test_decision_rom_range_is_the_signed_accumulator_width_exactly() -> None:
    """acc + bias must fit 19 bits, -2^18 .. 2^18 - 1; one past either end is refused."""
    half = 1 << 17
    for alpha, negative, bias_q in ((half, False, half - 1), (half, True, -half)):
        parsed = parse_package(render_model_package(_flat(alpha, negative, bias_q)))
        assert set(parsed["decision_rom"].tolist()) == {(-alpha if negative else alpha) + bias_q}
    for alpha, negative, bias_q in ((half, False, half), (half, True, -half - 1)):
        with pytest.raises(ValueError, match="acc \\+ bias exceeds the 19-bit accumulator"):
            render_model_package(_flat(alpha, negative, bias_q))


def test_edge_rom_marks_a_decision_of_zero_as_an_edge() -> None:
    for bias_q, edge in ((-100, 1), (-101, 0)):
        parsed = parse_package(render_model_package(_flat(100, False, bias_q)))
        assert parsed["edge_rom"].tolist() == [edge] * 512


def test_write_model_package_makes_missing_folders_and_overwrites(tmp_path: Path, committed: str) -> None:
    out = tmp_path / "a" / "b" / "svm_model_pkg.vhd"
    for _ in range(2):
        assert write_model_package(DEFAULT_MODEL_PATH, out) == out
        assert out.read_text(encoding="utf-8") == committed


def test_file_list_comments_are_cut_at_the_first_hash(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    listing = tmp_path / "files.txt"
    listing.write_text("# header\n  a.vhd  # the first # and more\n\nb.vhd\n#c.vhd\n", encoding="utf-8")
    monkeypatch.setattr(vhdl_model, "FILES_LIST", listing)
    assert hdl_sources() == [vhdl_model.HDL_DIR / "a.vhd", vhdl_model.HDL_DIR / "b.vhd"]
