"""Compare a regenerated reference page (``results/*.md``) with the committed one, number by number,
under the tolerances ``results/README.md`` states.

Tables are matched by their section heading and position, rows by their first cell, columns by
header. A number's tolerance depends on what it is:

- ``reference``: the INS-only and INS + GNSS rows and the flight table: 0.01 or 0.1 %, whichever is larger;
- ``statistic``: RMS, percentiles, protection levels and every other figure: 5 % or 0.1;
- ``extreme``: maxima and end-of-phase errors (columns named ``max`` or ``end of``): 10 % or 0.5;
- ``count``: fix and frame counts: 2 % of the pipeline's frames (at least 1);
- ``percent``: percentages (a column whose unit is %, or a ``%`` after the number): 2 points; the
  bounds of a "95 % CI" column are statistics.

A ``statistic`` with its committed 95 % interval "[lo, hi]" in the next column (a sweep's "median (m)"
then "median 95 % CI", "mean difference (m)" then "95 % CI (m)") is within tolerance under 5 % or 0.1,
or when the regenerated value lies inside [lo, hi]; each bound of that interval under 5 % or 0.1, or
when it moved by at most the committed width hi - lo. Another CPU can flip one seed's closed loop, and
the interval says how far the statistic then moves; the width is the farthest the statistic itself may
move inside it, and a bootstrap bound moves further than its statistic when one seed changes (the
resamples drawing that seed several times make the tails). The INS-only and INS + GNSS rows keep the
``reference`` rule (no visual fix to flip); counts, percentages, verdicts and "5 of 8" cells have no
interval beside them and keep theirs; a table without a "95 % CI" column has only the rules above.

Prose lines are compared with their numbers under the ``extreme`` tolerance; the versions line
(``Made with ...``) is reported but never fails the check. Bit-identical pages give no difference.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import NamedTuple

from harness.navigation import INS_GNSS, INS_ONLY

__all__ = ["Difference", "compare_pages", "TOLERANCES"]

TOLERANCES: dict[str, tuple[float, float]] = {  # kind -> (absolute, relative)
    "reference": (0.01, 0.001),
    "statistic": (0.1, 0.05),
    "extreme": (0.5, 0.10),
    "percent": (2.0, 0.0),
}
_COUNT_FRACTION = 0.02
_REFERENCE_ROWS = (INS_ONLY, INS_GNSS)
_COUNT_COLUMNS = ("fixes tried", "matcher accepted", "used", "used >3 px off", "frames", "of them >3 px off")
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?%?")
_CI = "95 % CI"
_INTERVAL = re.compile(r"\[(-?\d+(?:\.\d+)?), (-?\d+(?:\.\d+)?)\]")
_EPSILON = 1e-12
_VERSIONS_PREFIX = "Made with "


@dataclass(frozen=True)
class Difference:
    """One place where the pages differ; ``exceeded`` is False when it is within its tolerance."""

    page: str
    where: str
    committed: str
    regenerated: str
    tolerance: str
    exceeded: bool

    def line(self) -> str:
        """One human-readable line."""
        verdict = "EXCEEDS" if self.exceeded else "within"
        return f"{self.page}: {self.where}: {self.committed!r} -> {self.regenerated!r} ({verdict} {self.tolerance})"


@dataclass(frozen=True)
class _Interval:
    """A sweep statistic's committed 95 % interval, judging the statistic or (``bound``) its own bounds."""

    low: float
    high: float
    bound: bool

    def judge(self, committed: float, regenerated: float) -> tuple[bool, str]:
        """(within, rule text): the statistic inside the interval, a bound moved by at most its width."""
        interval = f"the committed 95 % CI [{self.low:g}, {self.high:g}]"
        if self.bound:
            width = self.high - self.low
            ok = abs(regenerated - committed) <= width + _EPSILON
            return ok, f"bound moved by {'at most' if ok else 'more than'} the width {width:g} of {interval}"
        ok = self.low - _EPSILON <= regenerated <= self.high + _EPSILON
        return ok, f"{'inside' if ok else 'outside'} {interval}"


@dataclass(frozen=True)
class _Table:
    heading: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


def _split(text: str) -> tuple[list[_Table], list[str]]:
    """The Markdown tables (with their section heading) and the other non-empty lines of a page."""
    tables: list[_Table] = []
    prose: list[str] = []
    heading = ""
    block: list[str] = []

    def flush() -> None:
        if len(block) >= 2:
            cells = [tuple(c.strip() for c in line.strip().strip("|").split("|")) for line in block]
            tables.append(_Table(heading, cells[0], tuple(cells[2:])))
        block.clear()

    for line in text.splitlines():
        if line.startswith("|"):
            block.append(line)
            continue
        flush()
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
        if line.strip():
            prose.append(line.strip())
    flush()
    return tables, prose


def _is_percent_column(column: str) -> bool:
    """A column of percentages: its unit is % ("used (%)", "misleading (% of time)", "killed %"), not a
    column that names a probability ("mean 95 % CI", "beyond INS + GNSS's 99 % bound")."""
    return "(%" in column or column.endswith(" %")


def _kind(table: _Table, column: str, row: str) -> str:
    if _is_percent_column(column):
        return "percent"
    if column in _COUNT_COLUMNS:
        return "count"
    if row in _REFERENCE_ROWS or table.heading == "Flight":
        return "reference"
    if column.startswith("max") or column.startswith("end of"):
        return "extreme"
    return "statistic"


def _interval(table: _Table, row: tuple[str, ...], column: int) -> _Interval | None:
    """The committed interval that also judges this cell: the cell's own ("... 95 % CI ..." column) or
    the one right of it; None when there is none or it is not "[lo, hi]"."""
    bound = _CI in table.columns[column]
    beside = column if bound else column + 1
    if beside >= len(table.columns) or _CI not in table.columns[beside]:
        return None
    match = _INTERVAL.fullmatch(row[beside])
    return None if match is None else _Interval(float(match[1]), float(match[2]), bound)


class _Verdict(NamedTuple):
    """One number's verdict; ``by_interval`` when only its committed 95 % interval admitted it."""

    within: bool
    tolerance: str
    by_interval: bool = False


def _within(a: float, b: float, kind: str, frames: float, interval: _Interval | None) -> _Verdict:
    if kind == "count":
        allowed = max(1.0, _COUNT_FRACTION * frames)
        return _Verdict(abs(a - b) <= allowed, f"count tolerance {allowed:g} (2 % of {frames:g} frames)")
    absolute, relative = TOLERANCES[kind]
    allowed = max(absolute, relative * abs(a))
    within, text = abs(a - b) <= allowed + _EPSILON, f"{kind} tolerance {allowed:.4g}"
    if within or interval is None:
        return _Verdict(within, text)
    inside, rule = interval.judge(a, b)
    return _Verdict(inside, rule if inside else f"{text}; {rule}", inside)


def _compare_cells(
    a: str, b: str, kind: str, frames: float, interval: _Interval | None = None
) -> tuple[bool, str] | None:
    """None when the cells are equal; else (within tolerance, tolerance text) of the cell's worst number:
    the first beyond, else the first only ``interval`` admitted, else the first (with an interval: the
    first that changed, so an unchanged bound does not name the tolerance)."""
    if a == b:
        return None
    na, nb = _NUMBER.findall(a), _NUMBER.findall(b)
    if not na or len(na) != len(nb) or _NUMBER.sub("#", a) != _NUMBER.sub("#", b):
        return False, "text must match"
    pairs = [(x, y) for x, y in zip(na, nb, strict=True) if interval is None or x != y]
    verdicts = []
    for x, y in pairs:
        cell_kind = "percent" if x.endswith("%") else kind
        cell_interval = interval if cell_kind == "statistic" else None
        verdicts.append(_within(float(x.rstrip("%")), float(y.rstrip("%")), cell_kind, frames, cell_interval))
    worst = min(verdicts, key=lambda v: (v.within, not v.by_interval))
    return worst.within, worst.tolerance


def _frames_by_pipeline(table: _Table) -> dict[str, float]:
    """The frames each pipeline tried: its ``fixes tried`` cell, or the sum of its ``frames`` cells."""
    totals: dict[str, float] = {}
    for column in ("fixes tried", "frames"):
        if column in table.columns:
            i = table.columns.index(column)
            for row in table.rows:
                value = _NUMBER.match(row[i]) if i < len(row) else None
                if value is not None:
                    totals[row[0]] = totals.get(row[0], 0.0) + float(value.group().rstrip("%"))
            break
    return totals


def _compare_tables(page: str, a: _Table, b: _Table, label: str) -> list[Difference]:
    if a.columns != b.columns:
        return [Difference(page, f"{label} columns", " | ".join(a.columns), " | ".join(b.columns), "must match", True)]
    found: list[Difference] = []
    keys_a = [_row_key(a, i) for i in range(len(a.rows))]
    keys_b = [_row_key(b, i) for i in range(len(b.rows))]
    if keys_a != keys_b:
        found.append(Difference(page, f"{label} rows", ", ".join(keys_a), ", ".join(keys_b), "must match", True))
        return found
    frames = _frames_by_pipeline(a)
    for key, row_a, row_b in zip(keys_a, a.rows, b.rows, strict=True):
        for i, (column, ca, cb) in enumerate(zip(a.columns[1:], row_a[1:], row_b[1:], strict=True), start=1):
            kind = _kind(a, column, row_a[0])
            verdict = _compare_cells(ca, cb, kind, frames.get(row_a[0], 0.0), _interval(a, row_a, i))
            if verdict is not None:
                found.append(Difference(page, f"{label} [{key}] {column}", ca, cb, verdict[1], not verdict[0]))
    return found


def _row_key(table: _Table, i: int) -> str:
    """The row's first cell, with the second when the first repeats (one pipeline, several outcomes)."""
    row = table.rows[i]
    if sum(r[0] == row[0] for r in table.rows) > 1 and len(row) > 2:
        return f"{row[0]} / {row[1]} / {row[2]}"
    return row[0]


def compare_pages(page: str, committed: str, regenerated: str) -> list[Difference]:
    """Every difference between two versions of one reference page."""
    if committed == regenerated:
        return []
    tables_a, prose_a = _split(committed)
    tables_b, prose_b = _split(regenerated)
    found: list[Difference] = []
    if [t.heading for t in tables_a] != [t.heading for t in tables_b]:
        headings = ", ".join(t.heading for t in tables_a), ", ".join(t.heading for t in tables_b)
        found.append(Difference(page, "tables", *headings, "must match", True))
    else:
        for n, (a, b) in enumerate(zip(tables_a, tables_b, strict=True)):
            found += _compare_tables(page, a, b, f"table {n + 1} ({a.heading or 'top'})")
    versions_a = [line for line in prose_a if line.startswith(_VERSIONS_PREFIX)]
    versions_b = [line for line in prose_b if line.startswith(_VERSIONS_PREFIX)]
    if versions_a != versions_b:
        found.append(Difference(page, "versions", " ".join(versions_a), " ".join(versions_b), "informative", False))
    prose_a = [line for line in prose_a if not line.startswith(_VERSIONS_PREFIX)]
    prose_b = [line for line in prose_b if not line.startswith(_VERSIONS_PREFIX)]
    if len(prose_a) != len(prose_b):
        found.append(Difference(page, "text", f"{len(prose_a)} lines", f"{len(prose_b)} lines", "must match", True))
        return found
    for n, (line_a, line_b) in enumerate(zip(prose_a, prose_b, strict=True)):
        verdict = _compare_cells(line_a, line_b, "extreme", 0.0)
        if verdict is not None:
            found.append(Difference(page, f"text line {n + 1}", line_a, line_b, verdict[1], not verdict[0]))
    return found
