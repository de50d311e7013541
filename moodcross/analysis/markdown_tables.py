"""The pieces every section of report.md is built from: markdown tables, a test's row, cells
and figure links (formatting only; each section's module assembles its own text).
"""

from __future__ import annotations

from typing import Any

from moodcross.analysis.formatting import format_num as fn
from moodcross.analysis.formatting import format_p
from moodcross.analysis.style import FIGURE_FILES

TEST_HEADER = ["comparison", "test", "statistic", "p", "effect size"]


def fp(p: float | None) -> str:
    """A p-value as report.md's test tables print it (scientific below 0.001)."""
    return format_p(p, ".2e")


def table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table; a "|" inside a cell is printed as "/" so it cannot split the cell."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c).replace("|", "/") for c in r) + " |" for r in rows]
    return "\n".join(lines)


def test_row(label: str, t: dict[str, Any]) -> list[str]:
    """One row under TEST_HEADER for a `TestResult` dict; an untestable test gives its reason."""
    if not t["testable"]:
        return [label, t["test"], "not testable", t["reason"], "n/a"]
    return [
        label,
        t["test"],
        fn(t["statistic"], ".3f"),
        fp(t["p_value"]),
        f"{fn(t['effect_size'], '.3f')} ({t['effect_size_name']})",
    ]


def desc_cell(d: dict[str, Any]) -> str:
    """A `describe` dict as "mean +/- SE (n = ...)"."""
    if d["mean"] is None:
        return "n/a (n = 0)"
    se = f" +/- {d['se']:.2f}" if d["se"] is not None else ""
    return f"{d['mean']:.2f}{se} (n = {d['n']})"


def figure(key: str, alt: str) -> str:
    """The markdown image link of figure `key` (its file name from `style.FIGURE_FILES`)."""
    return f"![{alt}]({FIGURE_FILES[key]})"
