"""The subsets of the trial table every analysis starts from, defined once.

Pooled (`study`), participant-level (`participant`) and robustness (`power`) statistics all
count "a completion time" and "an exploitation trial" the same way because they take them
from here.
"""

from __future__ import annotations

import pandas as pd

#: the two learned models, which are also the names of the two exploitation phases
LEARNED = ("unaware", "aware")
#: every pair of phases the study compares, in the order its tables list them
PHASE_PAIRS = (("explore", "unaware"), ("explore", "aware"), ("unaware", "aware"))


def completed(trials: pd.DataFrame) -> pd.DataFrame:
    """Trials with a completion time: the AV finished and did not crash."""
    return trials[(trials["crashed"] == 0) & trials["av_time"].notna()]


def exploitation(trials: pd.DataFrame) -> pd.DataFrame:
    """Exploitation trials with a `model` column (= phase)."""
    rows = trials[trials["phase"].isin(LEARNED)]
    return rows.assign(model=rows["phase"])
