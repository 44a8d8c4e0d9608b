"""One SIMD level for numpy, OpenCV and OpenBLAS: the switches, and that they reach the libraries."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from harness import simd


def test_cpu_flags_are_read_from_the_first_processor(tmp_path: Path) -> None:
    info = tmp_path / "cpuinfo"
    info.write_text(
        "processor\t: 0\nmodel name\t: Some CPU\nflags\t\t: fpu avx2 avx512f avx512bw\n\n"
        "processor\t: 1\nmodel name\t: Other\nflags\t\t: fpu\n"
    )
    assert simd._cpu_flags(info) == {"fpu", "avx2", "avx512f", "avx512bw"}
    assert simd._cpu_flags(tmp_path / "missing") == set()
    assert simd._cpuinfo_field("model name", info) == "Some CPU"
    assert simd._cpuinfo_field("model name", tmp_path / "missing") is None


def test_opencv_is_asked_to_disable_only_what_the_cpu_has() -> None:
    assert simd.opencv_features_to_disable({"avx2", "fma"}) == ""  # AMD Zen 2/3: nothing to disable, no warning
    assert simd.opencv_features_to_disable({"avx512f", "avx512bw"}) == "AVX512-SKX"
    assert simd.opencv_features_to_disable({"avx512bw", "avx512_vnni", "avx_vnni"}) == "AVX512-SKX,AVX512-CLX,AVX_VNNI"


def test_pins_on_x86_64_keep_what_the_user_set_and_leave_other_machines_alone(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(simd, "_cpu_flags", lambda: {"avx2", "fma", "avx512bw"})
    env: dict[str, str] = {"OPENBLAS_CORETYPE": "SkylakeX"}
    chosen = simd.pin_simd(env, machine="x86_64")
    assert chosen == {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR", "OPENCV_CPU_DISABLE": "AVX512-SKX"}
    assert env["OPENBLAS_CORETYPE"] == "SkylakeX"  # the user's own choice stays
    assert simd.pin_simd(env, machine="x86_64") == {}  # all set now
    assert simd.pin_simd({}, machine="x86_64")["OPENBLAS_CORETYPE"] == "Haswell"
    monkeypatch.setattr(simd, "_cpu_flags", lambda: {"sse4_2", "avx"})  # no AVX2: Haswell kernels would crash
    assert simd.pin_simd({}, machine="x86_64") == {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
    arm: dict[str, str] = {}
    assert simd.pin_simd(arm, machine="aarch64") == {} and arm == {}


def test_a_late_import_warns_only_where_avx512_would_be_used(monkeypatch: pytest.MonkeyPatch) -> None:
    import numpy  # noqa: F401  (loaded, as in any test process)

    monkeypatch.setattr(simd, "_cpu_flags", lambda: {"avx2"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert "numpy" in simd.warn_if_pinned_too_late()  # no AVX-512: nothing to warn about
    monkeypatch.setattr(simd, "_cpu_flags", lambda: {"avx2", "avx512f"})
    with pytest.warns(RuntimeWarning, match="imported before harness"):
        simd.warn_if_pinned_too_late()


@pytest.mark.skipif(sys.platform != "linux" or simd.platform.machine() != "x86_64", reason="x86-64 Linux only")
def test_importing_harness_first_pins_numpy_and_every_openblas() -> None:
    code = (
        "import json, os, harness, numpy, cv2, threadpoolctl\n"
        "blas = [i.get('architecture') for i in threadpoolctl.threadpool_info() if i['internal_api'] == 'openblas']\n"
        "keys = ('NPY_DISABLE_CPU_FEATURES', 'OPENBLAS_CORETYPE')\n"
        "print(json.dumps({'env': {k: os.environ.get(k) for k in keys}, 'blas': blas}))\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    seen = json.loads(out.stdout)
    assert seen["env"] == {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR", "OPENBLAS_CORETYPE": "Haswell"}
    assert seen["blas"] and set(seen["blas"]) == {"Haswell"}  # numpy's OpenBLAS and OpenCV's own
    assert "OPENCV: Trying to disable" not in out.stderr


@pytest.mark.skipif(sys.platform != "linux" or simd.platform.machine() != "x86_64", reason="x86-64 Linux only")
def test_the_test_process_itself_runs_pinned() -> None:
    """pytest-randomly imports numpy before any conftest; ``-p harness`` (pyproject's addopts) loads the
    harness earlier still, so in-process tests take the kernels every harness command takes. On an
    AVX-512 machine this fails without it (numpy's X86_V4 on, its OpenBLAS SkylakeX); on an AVX2
    machine those are off anyway."""
    import cv2  # noqa: F401  (its bundled OpenBLAS is one of the libraries pinned)
    import threadpoolctl
    from numpy._core._multiarray_umath import __cpu_features__

    assert not __cpu_features__["X86_V4"]
    blas = {i.get("architecture") for i in threadpoolctl.threadpool_info() if i["internal_api"] == "openblas"}
    assert blas == {"Haswell"}
