"""The reference-page comparison of ``harness reproduce --check``: each tolerance class, structure, text."""

from __future__ import annotations

from harness.eval.reference_check import compare_pages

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
| sobel/ncc | 8     | 7.88       | [6.24, 9.65]   | 50.0       | 0                                      |
"""


def test_interval_bounds_and_counts_under_a_percent_heading_are_not_percentages() -> None:
    """A "95 % CI" column holds metres: its bounds are statistics (5 % or 0.1), not percentages (2 points);
    a count of seeds "beyond the 99 % bound" is not a percentage either; "(%)" columns are."""
    cases = [  # (old, new, exceeded?)
        ("[6.24, 9.65]", "[6.24, 9.90]", False),  # 5 % of 9.65 = 0.48
        ("[6.24, 9.65]", "[5.90, 9.65]", True),  # 0.34 > 5 % of 6.24; within 2 "points"
        ("| 50.0       | 0 ", "| 50.0       | 1 ", True),  # one more seed beyond the bound
        ("| 50.0       |", "| 51.9       |", False),  # a percentage: 2 points
        ("| 50.0       |", "| 52.5       |", True),
    ]
    for old, new, exceeded in cases:
        (found,) = compare_pages("sweep.md", SWEEP_PAGE, _changed(old, new, SWEEP_PAGE))
        assert found.exceeded is exceeded, (old, new, found.line())


def test_structure_and_text_must_match() -> None:
    assert compare_pages("d", PAGE, _changed("| svr-float/ncc |", "| canny/ncc     |"))[0].exceeded
    assert compare_pages("d", PAGE, _changed("| RMS (m) |", "| RMSE (m) |"))[0].exceeded
    assert compare_pages("d", PAGE, _changed("ends the outage", "ends outage"))[0].exceeded
    assert not compare_pages("d", PAGE, _changed("0.86 m off", "0.90 m off"))[0].exceeded
    assert compare_pages("d", PAGE, _changed("0.86 m off", "2.00 m off"))[0].exceeded


def test_versions_line_is_reported_but_never_fails() -> None:
    (found,) = compare_pages("d", PAGE, _changed("numpy 2.4.6", "numpy 2.5.0"))
    assert found.where == "versions" and not found.exceeded
