"""Action statistics of the learned models (paper, section IV-B; Figs. 6 and 7).

Decisions carry their `model` (random | unaware | aware) but not the music, which comes from
the trial they belong to (`with_mood`). Only the two learned models' decisions are counted;
decisions the random policy took are left out.
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from moodcross.analysis.frames import LEARNED
from moodcross.analysis.load import ACTIONS, MOODS
from moodcross.analysis.stats import chi_square, proportion, wilson


def _table(by_model: dict[str, dict[str, int]]) -> list[list[int]]:
    """The 2x3 model x action count table."""
    return [[by_model[m][a] for a in ACTIONS] for m in LEARNED]


def with_mood(decisions: pd.DataFrame, trials: pd.DataFrame) -> pd.DataFrame:
    """Decisions joined with their trial's mood and phase."""
    keys = trials[["participant", "trial", "mood", "phase"]]
    return decisions.merge(keys, on=["participant", "trial"], how="left", validate="many_to_one")


def _counts(dec: pd.DataFrame) -> dict[str, int]:
    vc = dec["action"].value_counts()
    return {a: int(vc.get(a, 0)) for a in ACTIONS}


def _shares(counts: dict[str, int]) -> dict[str, float | None]:
    n = sum(counts.values())
    return {a: (k / n if n else None) for a, k in counts.items()}


def _share_ci(counts: dict[str, int]) -> dict[str, list[float | None]]:
    """95% Wilson interval of each action's share (the decisions of a trial are not
    independent, so read it as a lower bound on the uncertainty)."""
    n = sum(counts.values())
    return {a: list(wilson(k, n)) for a, k in counts.items()}


def _per_action(by_model: dict[str, dict[str, int]]) -> dict[str, Any]:
    """2x2 test per action: that action vs any other, unaware vs aware."""
    out = {}
    for action in ACTIONS:
        table = [
            [by_model[m][action], sum(by_model[m].values()) - by_model[m][action]] for m in LEARNED
        ]
        res = chi_square(table, list(LEARNED), [action, f"not {action}"]).to_dict()
        aware, unaware = (_shares(by_model[m])[action] for m in ("aware", "unaware"))
        res["share_difference"] = None if aware is None or unaware is None else aware - unaware
        out[action] = res
    return out


def action_frequencies(
    decisions: pd.DataFrame, trials: pd.DataFrame, point: str | None = None
) -> dict[str, Any]:
    """Action counts and shares of the learned models, by mood, with contingency tests.

    `by_mood[mood]` is the 2x3 model x action chi-square, `pooled` the same over both moods,
    `per_action` / `per_action_by_mood` the 2x2 test of each action (that action vs others).
    """
    dec = with_mood(decisions, trials)
    dec = dec[dec["model"].isin(LEARNED)]
    if point is not None:
        dec = dec[dec["point"] == point]
    counts = {
        m: {d: _counts(dec[(dec["model"] == m) & (dec["mood"] == d)]) for d in MOODS}
        for m in LEARNED
    }
    pooled = {m: _counts(dec[dec["model"] == m]) for m in LEARNED}
    return {
        "point": point or "all",
        "counts": counts,
        "shares": {m: {d: _shares(counts[m][d]) for d in MOODS} for m in LEARNED},
        "share_ci": {m: {d: _share_ci(counts[m][d]) for d in MOODS} for m in LEARNED},
        "pooled_counts": pooled,
        "pooled_shares": {m: _shares(pooled[m]) for m in LEARNED},
        "by_mood": {
            d: chi_square(
                _table({m: counts[m][d] for m in LEARNED}), list(LEARNED), list(ACTIONS)
            ).to_dict()
            for d in MOODS
        },
        "pooled": chi_square(_table(pooled), list(LEARNED), list(ACTIONS)).to_dict(),
        "per_action": _per_action(pooled),
        "per_action_by_mood": {d: _per_action({m: counts[m][d] for m in LEARNED}) for d in MOODS},
    }


def early_brake(decisions: pd.DataFrame) -> dict[str, Any]:
    """Share of BRAKE among the learned models' decisions at points start and mid."""
    dec = decisions[decisions["model"].isin(LEARNED) & decisions["point"].isin(("start", "mid"))]
    out: dict[str, Any] = {}
    for m in LEARNED:
        own = dec[dec["model"] == m]
        out[m] = proportion(int((own["action"] == "BRAKE").sum()), len(own))
        out[m]["by_point"] = {
            p: proportion(
                int(((own["point"] == p) & (own["action"] == "BRAKE")).sum()),
                int((own["point"] == p).sum()),
            )
            for p in ("start", "mid")
        }
    return out
