"""The reference-page comparison of ``harness reproduce --check``: each tolerance class, structure, text."""

from __future__ import annotations

from pathlib import Path

from harness.eval.reference_check import Difference, compare_pages

RESULTS = Path(__file__).resolve().parent.parent / "results"

PAGE = """# default

Made with Python 3.11.7, numpy 2.4.6; `constraints.txt` pins them.

## Horizontal navigation error

| pipeline      | RMS (m) | max (m) | fixes tried | used | used >3 px off | misleading (% of time) |
|---------------|---------|---------|-------------|------|----------------|------------------------|
| INS only      | 204.20  | 420.13  | -           | -    | -              | 0.0                    |
| svr-float/ncc | 1.08    | 3.32    | 345         | 335  | 0 (0.0%)       | 0.0                    |

svr-float/ncc ends the outage at 160 s 0.86 m off.

## Flight

| quantity | value |
|---|---|
| distance (m) | 7600.0 |
"""


def _changed(old: str, new: str, page: str = PAGE) -> str:
    assert old in page
    return page.replace(old, new, 1)


def test_identical_pages_have_no_difference() -> None:
    assert compare_pages("default.md", PAGE, PAGE) == []


def test_each_tolerance_class() -> None:
    cases = [  # (old, new, exceeded?)
        ("| 1.08    | 3.32", "| 1.13    | 3.32", False),  # statistic: 5 % or 0.1
        ("| 1.08    | 3.32", "| 1.20    | 3.32", True),
        ("| 3.32    | 345", "| 3.80    | 345", False),  # extreme: 10 % or 0.5
        ("| 3.32    | 345", "| 3.90    | 345", True),
        ("| 204.20  |", "| 204.40  |", False),  # reference row: 0.1 % of 204.2 = 0.204
        ("| 204.20  |", "| 204.50  |", True),
        ("| 345         | 335", "| 345         | 341", False),  # count: 2 % of 345 frames = 6.9
        ("| 345         | 335", "| 345         | 343", True),
        ("0 (0.0%)       | 0.0 ", "0 (0.0%)       | 1.9 ", False),  # percent: 2 points
        ("0 (0.0%)       | 0.0 ", "0 (0.0%)       | 2.5 ", True),
        ("| 7600.0 |", "| 7600.5 |", False),  # flight table: reference class, 0.1 % of 7600
        ("| 7600.0 |", "| 7609.0 |", True),
    ]
    for old, new, exceeded in cases:
        found = compare_pages("default.md", PAGE, _changed(old, new))
        assert len(found) == 1, (old, new, found)
        assert found[0].exceeded is exceeded, (old, new, found[0].line())


SWEEP_PAGE = """### RMS horizontal error, outage phase

| pipeline  | seeds | median (m) | median 95 % CI | a wins (%) | of them beyond INS + GNSS's 99 % bound |
|-----------|-------|------------|----------------|------------|----------------------------------------|
| sobel/ncc | 8     | 7.88       | [7.24, 8.65]   | 50.0       | 0                                      |
"""


def test_interval_bounds_and_counts_under_a_percent_heading_are_not_percentages() -> None:
    """A "95 % CI" column holds metres: its bounds are statistics (5 % or 0.1, or the interval's width), not
    percentages (2 points); a count of seeds "beyond the 99 % bound" is not a percentage; "(%)" columns are."""
    cases = [  # (old, new, exceeded?)
        ("[7.24, 8.65]", "[7.24, 8.90]", False),  # 5 % of 8.65 = 0.43
        ("[7.24, 8.65]", "[5.60, 8.65]", True),  # 1.64 > 5 % of 7.24 and > the width 1.41; within 2 "points"
        ("| 50.0       | 0 ", "| 50.0       | 1 ", True),  # one more seed beyond the bound
        ("| 50.0       |", "| 51.9       |", False),  # a percentage: 2 points
        ("| 50.0       |", "| 52.5       |", True),
    ]
    for old, new, exceeded in cases:
        (found,) = compare_pages("sweep.md", SWEEP_PAGE, _changed(old, new, SWEEP_PAGE))
        assert found.exceeded is exceeded, (old, new, found.line())


SEEDS_PAGE = """### RMS horizontal error, outage phase

| pipeline   | seeds | mean (m) | mean 95 % CI    | median (m) | median 95 % CI  | p95 (m) | p95 95 % CI     |
|------------|-------|----------|-----------------|------------|-----------------|---------|-----------------|
| INS + GNSS | 8     | 71.14    | [44.41, 101.35] | 59.20      | [27.82, 115.05] | 135.85  | [79.53, 147.05] |
| sobel/ncc  | 8     | 7.63     | [6.35, 9.14]    | 7.27       | [5.90, 9.65]    | 10.55   | [8.25, 11.04]   |

### Error at the end of the outage, against INS + GNSS

| pipeline  | seeds | median (m) | median 95 % CI | INS + GNSS median (m) | ended worse than INS + GNSS |
|-----------|-------|------------|----------------|-----------------------|-----------------------------|
| sobel/ncc | 8     | 10.59      | [8.17, 12.93]  | 150.62                | 0 of 8                      |

### Paired differences of RMS error, outage

| a - b                 | seeds | mean difference (m) | 95 % CI (m)    | a wins (%) | b wins (%) | verdict             |
|-----------------------|-------|---------------------|----------------|------------|------------|---------------------|
| canny/ncc - sobel/ncc | 8     | -0.33               | [-1.57, 0.90]  | 50.0       | 50.0       | no difference shown |
"""


def _one(old: str, new: str, page: str = SEEDS_PAGE) -> Difference:
    (found,) = compare_pages("sweeps/seeds.md", page, _changed(old, new, page))
    return found


def test_sweep_statistic_inside_its_committed_interval_is_within() -> None:
    """One seed's flip on another CPU moves a sweep statistic by more than 5 % but not out of the interval
    its seeds give it: within, and the tolerance says so."""
    cases = [  # (old, new, committed interval)
        ("| 7.27       |", "| 7.85       |", "[5.9, 9.65]"),  # median +8 %
        ("| 7.63     |", "| 7.02     |", "[6.35, 9.14]"),  # mean -8 %
        ("| 10.59      |", "| 11.44      |", "[8.17, 12.93]"),  # end-of-outage median +8 %
        ("| -0.33               |", "| 0.50                |", "[-1.57, 0.9]"),  # mean difference
    ]
    for old, new, interval in cases:
        found = _one(old, new)
        assert not found.exceeded, found.line()
        assert found.tolerance == f"inside the committed 95 % CI {interval}", found.line()
    assert _one("| 7.27       |", "| 7.60       |").tolerance == "statistic tolerance 0.3635"  # 4.5 %: the 5 % rule


def test_sweep_statistic_outside_its_committed_interval_exceeds() -> None:
    cases = [
        ("| 10.55   |", "| 11.40   |"),  # p95 +8 %, above 11.04
        ("| 7.27       |", "| 5.80       |"),  # median -20 %, below 5.90
        ("| -0.33               |", "| 1.00                |"),  # above 0.90
    ]
    for old, new in cases:
        found = _one(old, new)
        assert found.exceeded, found.line()
        assert "statistic tolerance" in found.tolerance and "outside the committed 95 % CI" in found.tolerance


def test_interval_bounds_may_move_by_the_committed_width() -> None:
    """A bound passes under the statistic rule or when it moved by at most the committed interval's width."""
    within = _one("[5.90, 9.65]", "[5.90, 11.00]")  # +1.35 <= 3.75
    assert not within.exceeded, within.line()
    assert within.tolerance == "bound moved by at most the width 3.75 of the committed 95 % CI [5.9, 9.65]"
    beyond = _one("[5.90, 9.65]", "[5.90, 13.50]")  # +3.85 > 3.75
    assert beyond.exceeded and "bound moved by more than the width 3.75" in beyond.tolerance, beyond.line()
    assert _one("[-1.57, 0.90]", "[-4.10, 0.90]").exceeded  # -2.53 > the width 2.47
    assert _one("[5.90, 9.65]", "[5.90, 10.05]").tolerance == "statistic tolerance 0.4825"  # the bound that moved


def test_statistics_without_an_interval_keep_their_rules() -> None:
    """The interval rule needs a "95 % CI" column beside the number: a scenario table's 8 % move, the
    reference rows, counts of seeds and verdict words keep their rules."""
    scenario = _changed("| 1.08    | 3.32", "| 7.27    | 3.32")
    assert _one("| 7.27    |", "| 7.85    |", scenario).exceeded  # 8 %, no interval beside it
    assert _one("| 59.20      |", "| 63.94      |").exceeded  # reference row: 0.1 %, though inside its interval
    assert _one("| 150.62                |", "| 162.67                |").exceeded  # no interval beside it
    assert _one("| 0 of 8                      |", "| 1 of 8                      |").exceeded
    assert _one("| no difference shown |", "| sobel/ncc better    |").exceeded


def test_every_committed_page_matches_itself() -> None:
    """Parsed and compared cell by cell (the extra blank line defeats the shortcut for identical pages)."""
    pages = sorted(RESULTS.glob("**/*.md"))
    assert pages
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert compare_pages(page.name, text, text + "\n") == [], page


def test_structure_and_text_must_match() -> None:
    assert compare_pages("d", PAGE, _changed("| svr-float/ncc |", "| canny/ncc     |"))[0].exceeded
    assert compare_pages("d", PAGE, _changed("| RMS (m) |", "| RMSE (m) |"))[0].exceeded
    assert compare_pages("d", PAGE, _changed("ends the outage", "ends outage"))[0].exceeded
    assert not compare_pages("d", PAGE, _changed("0.86 m off", "0.90 m off"))[0].exceeded
    assert compare_pages("d", PAGE, _changed("0.86 m off", "2.00 m off"))[0].exceeded


def test_versions_line_is_reported_but_never_fails() -> None:
    (found,) = compare_pages("d", PAGE, _changed("numpy 2.4.6", "numpy 2.5.0"))
    assert found.where == "versions" and not found.exceeded


def test_a_measured_one_seed_flip_of_a_sweep_page_is_within_tolerance() -> None:
    """The real case the interval rule is for: ``cross-date-idaho-seeds`` as session 12 committed it
    (numpy's BLAS on two threads flipped one Sobel fix of seed 5) against the same sweep regenerated
    with one thread (commit ffeec8a). The Sobel medians moved 5 to 8 %, beyond the 5 % rule, yet every
    difference lies inside the committed intervals."""
    data = Path(__file__).resolve().parent / "data" / "reference_check"
    committed = (data / "cross-date-idaho-seeds.two-blas-threads.md").read_text()
    regenerated = (data / "cross-date-idaho-seeds.one-blas-thread.md").read_text()
    found = compare_pages("cross-date-idaho-seeds.md", committed, regenerated)
    assert len(found) == 21 and not any(d.exceeded for d in found)
    medians = [d for d in found if d.where.endswith("] median (m)")]
    assert [(d.committed, d.regenerated) for d in medians] == [("6.34", "5.97"), ("7.88", "7.27")]
    assert all("inside the committed 95 % CI" in d.tolerance for d in medians)
