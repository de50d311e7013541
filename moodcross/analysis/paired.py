"""Generic participant-level tests: paired differences, a linear mixed model, Wilson intervals.

Like `moodcross.analysis.stats`, every test returns a `TestResult` and never raises on
degenerate data (``testable=False`` with a reason). Nothing here knows about the study.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from moodcross.analysis.stats import (
    TestResult,
    finite,
    finite_values,
    not_testable,
    wilson,
)

__all__ = ["mean_ci", "mixed_model", "paired", "paired_t", "wilcoxon", "wilson"]

CONFIDENCE = 0.95
PAIRED_T = "paired t-test (one-sample t of the per-participant differences), {alt}"
WILCOXON = "Wilcoxon signed-rank of the per-participant differences (zeros dropped), {alt}"
# exact p without ties (n <= 50), else the tie-corrected normal approximation
DZ = "Cohen's dz = mean / SD of the differences"
RANK_R = "matched-pairs rank-biserial r = (W+ - W-) / (W+ + W-)"
ALTERNATIVES = {"two-sided": "two-sided", "greater": "one-sided (H1: mean difference > 0)"}


def mean_ci(values: Any, confidence: float = CONFIDENCE) -> dict[str, Any]:
    """n, mean, SD, SE and the t-based confidence interval of the mean."""
    arr = finite_values(values)
    n = int(arr.size)
    out: dict[str, Any] = {"n": n, "mean": None, "sd": None, "se": None,
                           "ci_low": None, "ci_high": None}
    if n == 0:
        return out
    out["mean"] = float(arr.mean())
    if n > 1:
        sd = float(arr.std(ddof=1))
        se = sd / math.sqrt(n)
        half = float(stats.t.ppf(0.5 + confidence / 2, n - 1)) * se
        out |= {"sd": sd, "se": se, "ci_low": out["mean"] - half, "ci_high": out["mean"] + half}
    return out


def paired_t(diffs: Any, alternative: str = "two-sided") -> TestResult:
    """One-sample t-test of per-participant differences against 0; effect size dz."""
    d = finite_values(diffs)
    name = PAIRED_T.format(alt=ALTERNATIVES[alternative])
    detail = mean_ci(d)
    detail["n_zero"] = int((d == 0).sum())
    if d.size < 2:
        return not_testable(name, DZ, "fewer than 2 participants with both conditions", **detail)
    if d.var() == 0:
        return not_testable(name, DZ, "every participant's difference is the same", **detail)
    res = stats.ttest_1samp(d, 0.0, alternative=alternative)
    detail["df"] = int(d.size - 1)
    dz = float(d.mean() / d.std(ddof=1))
    return TestResult(name, finite(res.statistic), finite(res.pvalue), finite(dz), DZ,
                      detail=detail)


def wilcoxon(diffs: Any, alternative: str = "two-sided") -> TestResult:
    """Wilcoxon signed-rank test of the differences (zeros dropped, as in Wilcoxon's method)."""
    d = finite_values(diffs)
    name = WILCOXON.format(alt=ALTERNATIVES[alternative])
    nonzero = d[d != 0]
    detail: dict[str, Any] = {"n": int(d.size), "n_zero": int(d.size - nonzero.size),
                              "median": float(np.median(d)) if d.size else None}
    if nonzero.size < 1:
        return not_testable(name, RANK_R, "every participant's difference is 0", **detail)
    ranks = stats.rankdata(np.abs(nonzero))
    w_plus, w_minus = float(ranks[nonzero > 0].sum()), float(ranks[nonzero < 0].sum())
    # exact without ties (n <= 50); with ties the normal approximation (tie-corrected): scipy's
    # default there is a permutation test that takes ~0.5 s per test at n ~ 12
    ties = np.unique(np.abs(nonzero)).size < nonzero.size
    method = "exact" if nonzero.size <= 50 and not ties else "approx"
    with warnings.catch_warnings():  # scipy warns that small approximate samples are rough
        warnings.simplefilter("ignore")
        res = stats.wilcoxon(nonzero, alternative=alternative, method=method)
    detail["method"] = method
    detail |= {"w_plus": w_plus, "w_minus": w_minus}
    r = (w_plus - w_minus) / (w_plus + w_minus)
    return TestResult(name, finite(res.statistic), finite(res.pvalue), finite(r), RANK_R,
                      detail=detail)


def paired(diffs: Any, alternative: str = "two-sided") -> dict[str, Any]:
    """Both participant-level tests of a set of per-participant differences, as plain dicts."""
    return {"paired_t": paired_t(diffs, alternative).to_dict(),
            "wilcoxon": wilcoxon(diffs, alternative).to_dict()}


LMM = ("linear mixed model {formula}, random intercept per participant, REML, Wald z-test "
       "of {term}, two-sided")
CLUSTERED = ("OLS {formula} with participant-clustered SE (fallback: the mixed model did not "
             "converge), z-test of {term}, two-sided")
STD_COEF = "coefficient / residual SD"
FIT_METHODS = ("lbfgs", "bfgs", "powell")


def mixed_model(frame: pd.DataFrame, formula: str, term: str) -> TestResult:
    """``formula`` with a random intercept per participant (statsmodels MixedLM); test `term`.

    The optimizers of `FIT_METHODS` are tried in turn until one converges; their warnings
    are kept in ``detail.warnings``. If none converges (or the fit fails), the fallback is OLS
    with standard errors clustered by participant, which still respects the nesting; the test
    name says which was used. A term the data cannot estimate is not testable.
    """
    import statsmodels.formula.api as smf  # heavy; imported on first use

    value = formula.split("~")[0].strip()
    data = frame.dropna(subset=[value])
    groups = data["participant"].to_numpy()
    detail: dict[str, Any] = {"n": int(len(data)), "participants": int(np.unique(groups).size),
                              "formula": formula, "term": term, "warnings": []}
    name = LMM.format(formula=formula, term=term)
    if detail["participants"] < 2 or len(data) < 5:
        return not_testable(name, STD_COEF, "fewer than 2 participants or 5 trials", **detail)
    if data[value].var() == 0:
        return not_testable(name, STD_COEF, "all values identical", **detail)
    fit = None
    for method in FIT_METHODS:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                candidate = smf.mixedlm(formula, data, groups=groups).fit(reml=True, method=method)
            except (ValueError, np.linalg.LinAlgError) as exc:
                detail["warnings"].append(f"{method}: {type(exc).__name__}: {exc}")
                continue
        detail["warnings"] += sorted({f"{method}: {w.message}" for w in caught})
        if candidate.converged and term in candidate.params.index:
            fit, detail["method"] = candidate, method
            break
    if fit is None:
        return _clustered(data, formula, term, detail)
    coef = float(fit.params[term])
    scale = float(fit.scale)
    detail |= {"coefficient": coef, "std_error": finite(fit.bse[term]), "converged": True,
               "participant_variance": finite(float(fit.cov_re.iloc[0, 0])),
               "residual_variance": finite(scale)}
    return TestResult(name, finite(fit.tvalues[term]), finite(fit.pvalues[term]),
                      finite(coef / math.sqrt(scale)) if scale > 0 else None, STD_COEF,
                      detail=detail)


def _clustered(data: pd.DataFrame, formula: str, term: str, detail: dict[str, Any]) -> TestResult:
    import statsmodels.formula.api as smf

    name = CLUSTERED.format(formula=formula, term=term)
    detail |= {"converged": False, "method": "ols-cluster"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fit = smf.ols(formula, data).fit(cov_type="cluster",
                                             cov_kwds={"groups": data["participant"]})
        except (ValueError, np.linalg.LinAlgError) as exc:
            return not_testable(name, STD_COEF, f"the model cannot be fitted ({exc})", **detail)
    if term not in fit.params.index or not math.isfinite(float(fit.bse[term])):
        return not_testable(name, STD_COEF, f"{term} cannot be estimated", **detail)
    coef = float(fit.params[term])
    detail |= {"coefficient": coef, "std_error": finite(fit.bse[term])}
    resid_sd = math.sqrt(fit.scale) if fit.scale > 0 else None
    return TestResult(name, finite(fit.tvalues[term]), finite(fit.pvalues[term]),
                      finite(coef / resid_sd) if resid_sd else None, STD_COEF, detail=detail)
