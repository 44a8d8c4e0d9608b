"""What the harness keeps in its cache folder (``$HARNESS_CACHE_DIR`` or ``~/.cache/harness``):
generated synthetic tiles, the GHDL cosimulation builds and tables (``rtl/``), synthesis reports
(``synth/``), the compiled truth-table kernels of the bit-parallel edge map (``kernels/``). Everything
there is derived and is rebuilt on demand."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from harness.geo.source import cache_dir

__all__ = ["CacheEntry", "cache_entries", "clear_cache"]


@dataclass(frozen=True)
class CacheEntry:
    """One top-level item of the cache folder and its size on disk (bytes, files included recursively)."""

    path: Path
    bytes: int
    files: int


def _size(path: Path) -> tuple[int, int]:
    if path.is_file():
        return path.stat().st_size, 1
    files = [p for p in path.rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files), len(files)


def cache_entries(folder: Path | None = None) -> list[CacheEntry]:
    """The top-level items of the cache folder, largest first (empty when there is no cache)."""
    root = folder or cache_dir()
    if not root.is_dir():
        return []
    entries = [CacheEntry(p, *_size(p)) for p in root.iterdir()]
    return sorted(entries, key=lambda e: (-e.bytes, e.path.name))


def clear_cache(folder: Path | None = None) -> int:
    """Delete everything in the cache folder; returns the bytes freed. The folder itself stays."""
    freed = 0
    for entry in cache_entries(folder):
        freed += entry.bytes
        if entry.path.is_dir() and not entry.path.is_symlink():
            shutil.rmtree(entry.path)
        else:
            entry.path.unlink()
    return freed
