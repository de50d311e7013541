"""The claims table's verdicts and the order in which every rule reaches one.

Both levels of the table, the paper's pooled rules (`claims`) and the participant-level rules
(`participant_claims`), decide through these, so a claim is judged the same way at both.
"""

from __future__ import annotations

from typing import Any

from moodcross.analysis.load import MOODS

REPRODUCED, NOT_REPRODUCED, NOT_TESTABLE = "reproduced", "not reproduced", "not testable here"

#: claim 5 at both levels: the largest BRAKE share at decision points 1-2 that still counts as
#: "neither model took the BRAKE action"
EARLY_BRAKE_MAX = 0.01

#: The order every rule applies (docs/report.md): data missing -> not testable here; claimed
#: direction false -> not reproduced; a needed test not computable -> not testable here;
#: otherwise the p-value thresholds decide.
ORDER = (
    "Every rule is applied in this order: (a) not testable here if a group the rule compares "
    "is missing or too small; (b) not reproduced if the claimed direction does not hold in the "
    "means or shares, over both moods or, for claims 1-4 and 8 (the aware model's advantage), "
    "under either music alone; (c) not testable here if the direction holds but a needed test "
    "cannot be computed (e.g. no variance); (d) otherwise reproduced iff the p-value "
    "conditions hold."
)


def decide(data: bool, direction: bool, testable: bool, significant: bool) -> str:
    """The verdict in the documented order (see ORDER)."""
    if not data:
        return NOT_TESTABLE
    if not direction:
        return NOT_REPRODUCED
    if not testable:
        return NOT_TESTABLE
    return REPRODUCED if significant else NOT_REPRODUCED


def p_below(test: dict[str, Any], alpha: float) -> bool:
    """True iff the test (a `TestResult` dict) could run and its p-value is below `alpha`."""
    return bool(test["testable"] and test["p_value"] is not None and test["p_value"] < alpha)


def with_music(verdict: str, music: dict[str, Any] | None) -> str:
    """Step (b) of ORDER under each music: a claimed advantage must point the claimed way
    under happy and under sad music alone (a mood without data: not testable)."""
    if music is None or verdict != REPRODUCED:
        return verdict
    if any(music[m]["direction"] == "none" for m in MOODS):
        return NOT_TESTABLE
    return REPRODUCED if music["holds_under_each"] else NOT_REPRODUCED
