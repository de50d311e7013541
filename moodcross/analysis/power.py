"""Power analysis and robustness check of the core result (paper, section IV-A).

Core result: the aware model's completion time is shorter than the unaware model's
(exploitation trials, crashed and unfinished trials left out, unpaired).

- Power: Cohen's d of unaware vs aware (> 0: aware faster), statsmodels `TTestIndPower`:
  trials per group needed for power 0.8 at alpha 0.05 (two-sided, equal groups), and that
  number divided by the trials each participant gives one model (derived from the data: mean
  count of trial rows per participant per exploitation model; 48 in the paper's protocol).
- Robustness: the core test (Welch t-test and Mann-Whitney U) repeated on 10 random subsamples
  of 16 participants drawn without replacement, subsample i (0-9) from the study's keyed
  stream ``moodcross.seeds.study_stream(seed, "subsample", i)`` (seed from config.toml; one
  stream per draw, so a draw never depends on how many came before it). A subsample
  reproduces iff the aware mean is lower and both p < 0.05. With 16 or fewer participants the
  subsample size is round(16/22 * N), at least 2 (a proper subset where possible).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pandas as pd

from moodcross.analysis.frames import completed
from moodcross.analysis.stats import ALPHA, two_sample
from moodcross.seeds import study_stream

POWER = 0.8
SUBSAMPLES = 10
SUBSAMPLE_SIZE = 16
PAPER_PARTICIPANTS = 22


def trials_per_model_per_participant(trials: pd.DataFrame) -> float | None:
    """Mean number of trial rows a participant gives one exploitation model."""
    rows = trials[trials["phase"].isin(("unaware", "aware"))]
    if rows.empty:
        return None
    return float(rows.groupby(["participant", "phase"]).size().mean())


def power_analysis(trials: pd.DataFrame, core_welch: dict[str, Any]) -> dict[str, Any]:
    """Sample size for power 0.8 at alpha 0.05 given the observed Cohen's d of the core test."""
    from statsmodels.stats.power import TTestIndPower  # heavy; imported on first use

    d = core_welch["effect_size"]
    per = trials_per_model_per_participant(trials)
    out: dict[str, Any] = {
        "test": "statsmodels TTestIndPower, two-sided, equal group sizes",
        "effect_size_name": "Cohen's d, (unaware - aware) / pooled SD (> 0: aware faster)",
        "cohens_d": d,
        "alpha": ALPHA,
        "power": POWER,
        "n_unaware": core_welch["detail"].get("n_a"),
        "n_aware": core_welch["detail"].get("n_b"),
        "trials_per_model_per_participant": per,
        "trials_needed_per_group": None,
        "participants_needed": None,
        "participants_needed_ceil": None,
        "achieved_power": None,
        "testable": False,
        "reason": "",
    }
    if d is None or abs(d) < 1e-9:
        out["reason"] = "no effect size (core test not testable or d = 0)"
        return out
    analysis = TTestIndPower()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            n = float(
                analysis.solve_power(
                    effect_size=abs(d), alpha=ALPHA, power=POWER, ratio=1.0, alternative="two-sided"
                )
            )
        except Exception as exc:  # statsmodels' root finder may fail for extreme d
            out["reason"] = f"solve_power failed: {exc}"
            return out
        n_a, n_b = out["n_unaware"], out["n_aware"]
        achieved = float(
            analysis.power(
                effect_size=abs(d), nobs1=n_a, ratio=n_b / n_a, alpha=ALPHA, alternative="two-sided"
            )
        )
        if not math.isfinite(achieved):  # statsmodels can return NaN when power ~ 1
            achieved = _power_nct(abs(d), n_a, n_b)
    if not math.isfinite(n):
        out["reason"] = "solve_power returned no finite sample size"
        return out
    out |= {"trials_needed_per_group": n, "achieved_power": achieved, "testable": True}
    if per:
        out["participants_needed"] = n / per
        out["participants_needed_ceil"] = math.ceil(n / per)
    return out


def _power_nct(d: float, n_a: int, n_b: int) -> float:
    """Two-sided power of the pooled t-test from the noncentral t distribution."""
    from scipy import stats

    df = n_a + n_b - 2
    nc = d * math.sqrt(n_a * n_b / (n_a + n_b))
    crit = stats.t.ppf(1 - ALPHA / 2, df)
    return float(stats.nct.sf(crit, df, nc) + stats.nct.cdf(-crit, df, nc))


def subsample_size(n_participants: int) -> int:
    if n_participants > SUBSAMPLE_SIZE:
        return SUBSAMPLE_SIZE
    return max(2, round(SUBSAMPLE_SIZE / PAPER_PARTICIPANTS * n_participants))


def core_test(trials: pd.DataFrame) -> dict[str, Any]:
    done = completed(trials)
    unaware = done.loc[done["phase"] == "unaware", "av_time"].to_numpy(dtype=float)
    aware = done.loc[done["phase"] == "aware", "av_time"].to_numpy(dtype=float)
    return two_sample(unaware, aware)


def reproduces(tests: dict[str, Any]) -> bool | None:
    """None if a test is not testable; else aware mean lower and both p < 0.05."""
    welch, mwu = tests["welch_t"], tests["mann_whitney_u"]
    if not (welch["testable"] and mwu["testable"]):
        return None
    return bool(
        welch["detail"]["difference"] > 0 and welch["p_value"] < ALPHA and mwu["p_value"] < ALPHA
    )


def robustness(trials: pd.DataFrame, seed: int) -> dict[str, Any]:
    """The core test on random participant subsamples; how many reproduce it."""
    ids = np.array(sorted(trials["participant"].unique()))
    k = subsample_size(len(ids))
    out: dict[str, Any] = {
        "subsamples": SUBSAMPLES,
        "subsample_size": k,
        "participants": int(len(ids)),
        "seed": seed,
        "rng": ("moodcross.seeds.study_stream(seed, 'subsample', i).choice(participants, "
                "size, replace=False) for subsample i = 0-9"),
        "rule": "reproduced iff aware mean < unaware mean, Welch p < 0.05, Mann-Whitney p < 0.05",
        "note": "",
        "runs": [],
        "reproduced": None,
        "testable_runs": 0,
    }
    if len(ids) < 2:
        out["note"] = "fewer than 2 participants: not testable"
        return out
    if k >= len(ids):
        k = len(ids)
        out["note"] = f"only {len(ids)} participants: every subsample is the whole set"
    elif len(ids) <= SUBSAMPLE_SIZE:
        out["note"] = (
            f"only {len(ids)} participants: subsamples of round(16/22 * {len(ids)}) "
            f"= {k} instead of 16"
        )
    out["subsample_size"] = k
    for i in range(SUBSAMPLES):
        chosen = np.sort(study_stream(seed, "subsample", i).choice(ids, size=k, replace=False))
        tests = core_test(trials[trials["participant"].isin(chosen)])
        out["runs"].append(
            {
                "participants": [int(i) for i in chosen],
                "mean_unaware": tests["welch_t"]["detail"].get("mean_a"),
                "mean_aware": tests["welch_t"]["detail"].get("mean_b"),
                "welch_p": tests["welch_t"]["p_value"],
                "mann_whitney_p": tests["mann_whitney_u"]["p_value"],
                "reproduced": reproduces(tests),
            }
        )
    flags = [r["reproduced"] for r in out["runs"]]
    out["testable_runs"] = sum(f is not None for f in flags)
    out["reproduced"] = sum(bool(f) for f in flags) if out["testable_runs"] else None
    return out
