"""One SIMD level for numpy, OpenCV and OpenBLAS on every x86-64 machine: x86-64-v3 (AVX2 + FMA).

numpy, OpenCV and OpenBLAS pick their kernels by the CPU at load time, and the AVX-512 kernels round
differently from the AVX2 ones (numpy's float64 exp / log / trigonometry, OpenBLAS's GEMM blocking,
some of OpenCV's filters). A closed loop amplifies a last-bit difference: flown on an AMD EPYC (AVX2),
the reference tables made on an AVX-512 Intel machine moved beyond their tolerances (the default
scenario's SVR RMS error 1.28 m against 1.13 m; session 16). :func:`pin_simd` sets the libraries'
own environment switches so that a machine with AVX-512 takes the same AVX2 paths as one without;
it must run before the libraries load, so ``harness/__init__.py`` calls it first. A switch the user
has set is left alone. Other architectures (ARM) are left alone: their results agree with the
reference tables only within tolerance.
"""

from __future__ import annotations

import os
import platform
import sys
import warnings
from pathlib import Path

__all__ = ["PINNED_LIBRARIES", "cpu_model", "opencv_features_to_disable", "pin_simd", "warn_if_pinned_too_late"]

PINNED_LIBRARIES = ("numpy", "cv2")  # pinning is void once one of these has been imported
_NUMPY_ABOVE_V3 = "X86_V4 AVX512_ICL AVX512_SPR"  # numpy 2.x's dispatch targets above x86-64-v3
_OPENBLAS_CORE = "Haswell"  # OpenBLAS's AVX2 kernels (what it already uses on AMD Zen)
# OpenCV's dispatch targets above AVX2 and the /proc/cpuinfo flag each needs (OpenCV warns when asked
# to disable a feature the CPU lacks)
_OPENCV_ABOVE_AVX2 = {"AVX512-SKX": "avx512bw", "AVX512-CLX": "avx512_vnni", "AVX_VNNI": "avx_vnni"}


def _cpuinfo_field(name: str, cpuinfo: Path = Path("/proc/cpuinfo")) -> str | None:
    """The first processor's ``name`` line in ``/proc/cpuinfo``, after its colon (None where there is none)."""
    try:
        text = cpuinfo.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith(name):
            return line.split(":", 1)[1].strip()
    return None


def _cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> set[str]:
    """The first processor's flags in ``/proc/cpuinfo`` (empty where there is none: not Linux)."""
    return set((_cpuinfo_field("flags", cpuinfo) or "").split())


def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo``, "unknown" where there is none."""
    return _cpuinfo_field("model name") or "unknown"


def opencv_features_to_disable(flags: set[str]) -> str:
    """OPENCV_CPU_DISABLE's value for a CPU with these flags: its features above AVX2, comma-separated."""
    return ",".join(name for name, flag in _OPENCV_ABOVE_AVX2.items() if flag in flags)


def pin_simd(environ: dict[str, str] | None = None, machine: str | None = None) -> dict[str, str]:
    """Set the switches (in ``environ``, default ``os.environ``) that hold numpy, OpenCV and OpenBLAS to
    x86-64-v3 on an x86-64 ``machine`` (default this one); return those it set. Nothing on other machines."""
    env = os.environ if environ is None else environ
    if (machine or platform.machine()).lower() not in ("x86_64", "amd64"):
        return {}
    flags = _cpu_flags()
    wanted = {
        "NPY_DISABLE_CPU_FEATURES": _NUMPY_ABOVE_V3,
        # Haswell kernels on a CPU without AVX2 + FMA would be illegal instructions: leave OpenBLAS its choice
        "OPENBLAS_CORETYPE": _OPENBLAS_CORE if {"avx2", "fma"} <= flags else "",
        "OPENCV_CPU_DISABLE": opencv_features_to_disable(flags),
    }
    chosen = {key: value for key, value in wanted.items() if value and key not in env}
    env.update(chosen)
    return chosen


def warn_if_pinned_too_late() -> list[str]:
    """Warn when numpy or OpenCV was imported before the harness on a CPU with AVX-512 (their kernels
    are then the CPU's, and the results may differ from the reference tables); return those libraries."""
    early = [name for name in PINNED_LIBRARIES if name in sys.modules]
    if early and "avx512f" in _cpu_flags():
        warnings.warn(
            f"{' and '.join(early)} imported before harness: their AVX-512 kernels stay in use, so results may "
            "differ from the reference tables beyond their tolerances; import harness first",
            RuntimeWarning,
            stacklevel=3,
        )
    return early
