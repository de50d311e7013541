"""How the report prints a number: p-values, plain numbers and shares as percentages.

Kept apart so that the claims table, report.md, the figures' titles and the comparison tables
print one value one way, and none of them has to import another to do so.
"""

from __future__ import annotations


def format_p(p: float | None, small: str = ".2g") -> str:
    """A p-value for people: 3 decimals, or `small` (scientific) format below 0.001."""
    if p is None:
        return "n/a"
    if p <= 0.0:  # underflow: the true p is below the smallest double, never 0
        return "< 1e-300"
    return format(p, small) if p < 0.001 else f"{p:.3f}"


def format_num(x: float | None, fmt: str = ".2f") -> str:
    """`x` in format `fmt`, or "n/a" for a value the statistics could not give."""
    return "n/a" if x is None else format(x, fmt)


def format_pct(x: float | None, fmt: str = ".1f") -> str:
    """A share (0-1) as a percentage, e.g. 0.125 -> "12.5%"; "n/a" for None."""
    return "n/a" if x is None else format(100 * x, fmt) + "%"
