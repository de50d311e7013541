"""The study's statistics at participant level: the analysis that respects the design.

Trials are nested in participants: each participant meets both exploitation models, so the
paper's question "is the aware model faster?" is a within-participant comparison. Here every
comparison is made on per-participant means (or shares, or rates): one difference per
participant, tested with the paired t-test and the Wilcoxon signed-rank test; completion time
and speed also get a linear mixed model with a random intercept per participant. The pooled,
unpaired tests of `moodcross.analysis.study` stay beside these, since they are what the paper
reported.

Same conventions as `study`: completion time = `av_time` of trials where the AV finished and
did not crash; differences are named "a - b"; a participant without both conditions is left
out of that comparison (the count is in each test's detail).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pandas as pd

from moodcross.analysis.actions import with_mood
from moodcross.analysis.frames import LEARNED, PHASE_PAIRS, completed, exploitation
from moodcross.analysis.load import ACTIONS, MOODS, PHASES, RunData
from moodcross.analysis.paired import mean_ci, mixed_model, paired
from moodcross.analysis.stats import ALPHA

POWER = 0.8
EARLY_POINTS = ("start", "mid")
MODEL_TERM = "C(model)[T.unaware]"  # reference model 'aware': coefficient = unaware - aware
INTERACTION_TERM = "C(model)[T.unaware]:C(mood)[T.sad]"


def _pivot(frame: pd.DataFrame, value: str, columns: list[str]) -> pd.DataFrame:
    return frame.pivot_table(index="participant", columns=columns, values=value, aggfunc="mean")


def _diff(table: pd.DataFrame, a: Any, b: Any) -> pd.Series:
    """a - b per participant, for participants who have both."""
    if a not in table.columns or b not in table.columns:
        return pd.Series(dtype=float)
    return (table[a] - table[b]).dropna()


def _series(diffs: pd.Series) -> list[dict[str, Any]]:
    return [{"participant": int(p), "value": float(v)} for p, v in diffs.items()]


def phase_tests(trials: pd.DataFrame) -> dict[str, Any]:
    """Per-participant mean completion time per phase; every pair of phases compared paired."""
    table = _pivot(completed(trials), "av_time", ["phase"])
    out: dict[str, Any] = {"means": {p: mean_ci(table[p] if p in table else []) for p in PHASES}}
    for a, b in PHASE_PAIRS:
        out[f"{a}_vs_{b}"] = paired(_diff(table, a, b))
    return out


def _model_effect(trials: pd.DataFrame, value: str, sign: int) -> dict[str, Any]:
    """sign * (unaware - aware) per participant, overall and per mood; mixed models."""
    done = exploitation(completed(trials))
    overall = sign * _diff(_pivot(done, value, ["model"]), "unaware", "aware")
    by_mood_table = _pivot(done, value, ["model", "mood"])
    per_mood = {m: sign * _diff(by_mood_table, ("unaware", m), ("aware", m)) for m in MOODS}
    both = pd.concat(per_mood, axis=1).dropna()
    between = both["sad"] - both["happy"] if len(both) else pd.Series(dtype=float)
    additive = mixed_model(done, f"{value} ~ C(model) + C(mood)", MODEL_TERM).to_dict()
    inter = mixed_model(done, f"{value} ~ C(model) * C(mood)", INTERACTION_TERM).to_dict()
    for fit in (additive, inter):  # estimate in the direction of the difference reported
        coef = fit["detail"].get("coefficient")
        fit["estimate"] = None if coef is None else sign * coef
        if fit["testable"]:
            fit["statistic"] = None if fit["statistic"] is None else sign * fit["statistic"]
            fit["effect_size"] = None if fit["effect_size"] is None else sign * fit["effect_size"]
    return {
        "difference": {"summary": mean_ci(overall), **paired(overall)},
        "by_mood": {m: {"summary": mean_ci(d), **paired(d)} for m, d in per_mood.items()},
        "mood_difference": {"summary": mean_ci(between), **paired(between)},
        "mixed_model": additive,
        "interaction": inter,
        "per_participant": {
            "all": _series(overall), **{m: _series(d) for m, d in per_mood.items()}},
    }


def completion(trials: pd.DataFrame) -> dict[str, Any]:
    """gain = unaware - aware mean time (s) per participant; `mood_difference` = gain[sad] -
    gain[happy]; the mixed models' estimates are on the same scale (s)."""
    return _model_effect(trials, "av_time", +1)


def speed(trials: pd.DataFrame) -> dict[str, Any]:
    """diff = aware - unaware mean AV speed (m/s) per participant; likewise by mood."""
    return _model_effect(trials, "av_mean_speed", -1)


def _shares(dec: pd.DataFrame) -> pd.DataFrame:
    """Per participant and model, the share of each action (columns (model, action))."""
    counts = dec.groupby(["participant", "model", "action"]).size().unstack("action")
    counts = counts.reindex(columns=list(ACTIONS)).fillna(0.0)
    shares = counts.div(counts.sum(axis=1), axis=0)
    return shares.unstack("model")


def _action_tests(dec: pd.DataFrame) -> dict[str, Any]:
    table = _shares(dec) if len(dec) else pd.DataFrame()
    out: dict[str, Any] = {}
    for action in ACTIONS:
        diffs = _diff(table, (action, "aware"), (action, "unaware"))
        out[action] = {"summary": mean_ci(diffs), **paired(diffs)}
    return out


def actions(decisions: pd.DataFrame, trials: pd.DataFrame) -> dict[str, Any]:
    """Per-participant share of each action, aware - unaware, paired (all decision points).

    Why paired shares and not a mixed logistic model: statsmodels has no frequentist mixed
    logistic model (only a variational-Bayes one without p-values), and the share difference
    per participant is the same quantity the paper's figure shows, tested across the units
    that were actually sampled."""
    dec = with_mood(decisions, trials)
    dec = dec[dec["model"].isin(LEARNED)]
    out = _action_tests(dec)
    early = dec[dec["point"].isin(EARLY_POINTS)]
    brake = early.assign(brake=(early["action"] == "BRAKE").astype(float))
    by_model = brake.groupby(["model", "participant"])["brake"].mean()
    out_brake = {}
    for m in LEARNED:
        rates = by_model[m] if m in by_model.index.get_level_values(0) else pd.Series(dtype=float)
        out_brake[m] = {"participants": int(len(rates)),
                        "max_share": float(rates.max()) if len(rates) else None,
                        "participants_over_1pct": int((rates > 0.01).sum())}
    return {
        "all_points": out,
        # the per-music directions of claim 4 and the intersection point of claim 8 (Fig. 7)
        "all_points_by_mood": {m: _action_tests(dec[dec["mood"] == m]) for m in MOODS},
        "stopline": {m: _action_tests(dec[(dec["point"] == "stopline") & (dec["mood"] == m)])
                     for m in MOODS},
        "early_points": {
            p: {m: _action_tests(dec[(dec["point"] == p) & (dec["mood"] == m)]) for m in MOODS}
            for p in EARLY_POINTS
        },
        "early_brake": out_brake,
    }


def crashes(trials: pd.DataFrame) -> dict[str, Any]:
    """Per-participant crash rate per model; aware - unaware, two-sided and one-sided."""
    rows = exploitation(trials)
    table = _pivot(rows.assign(crashed=rows["crashed"].astype(float)), "crashed", ["model"])
    diffs = _diff(table, "aware", "unaware")
    return {
        "rates": {m: mean_ci(table[m] if m in table else []) for m in LEARNED},
        "aware_minus_unaware": {"summary": mean_ci(diffs), **paired(diffs)},
        "aware_higher_one_sided": paired(diffs, "greater"),
        "family": crash_family(trials),
    }


def crash_family(trials: pd.DataFrame) -> dict[str, Any]:
    """Claim 9's tests (Fig. 8: crash rates about the same in every phase and music): per
    participant crash rate, each pair of phases (a - b) and sad - happy within each phase."""
    rows = trials.assign(crashed=trials["crashed"].astype(float))
    by_phase = _pivot(rows, "crashed", ["phase"])
    by_mood = _pivot(rows, "crashed", ["phase", "mood"])
    out: dict[str, Any] = {}
    for a, b in PHASE_PAIRS:
        d = _diff(by_phase, a, b)
        out[f"{a}_vs_{b}"] = {"summary": mean_ci(d), **paired(d)}
    for phase in PHASES:
        d = _diff(by_mood, (phase, "sad"), (phase, "happy"))
        out[f"{phase}_sad_vs_happy"] = {"summary": mean_ci(d), **paired(d)}
    return out


def power(gain: dict[str, Any]) -> dict[str, Any]:
    """Participants needed for power 0.8 from the participant-level effect size dz of the
    gain (statsmodels `TTestPower`, paired/one-sample, two-sided, alpha 0.05)."""
    from statsmodels.stats.power import TTestPower

    t = gain["paired_t"]
    dz, n = t["effect_size"], t["detail"]["n"]
    out: dict[str, Any] = {
        "test": "statsmodels TTestPower (paired t), two-sided", "effect_size_name": "dz",
        "dz": dz, "alpha": ALPHA, "power": POWER, "participants": n,
        "participants_needed": None, "participants_needed_ceil": None, "achieved_power": None,
        "testable": False, "reason": "",
    }
    if dz is None or abs(dz) < 1e-9 or n < 2:
        out["reason"] = "no participant-level effect size (paired test not testable or dz = 0)"
        return out
    analysis = TTestPower()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            needed = float(analysis.solve_power(effect_size=abs(dz), alpha=ALPHA, power=POWER,
                                                alternative="two-sided"))
        except Exception as exc:  # statsmodels' root finder may fail for extreme dz
            out["reason"] = f"solve_power failed: {exc}"
            return out
        achieved = float(analysis.power(effect_size=abs(dz), nobs=n, alpha=ALPHA,
                                        alternative="two-sided"))
    if not math.isfinite(needed):
        out["reason"] = "solve_power returned no finite sample size"
        return out
    if not math.isfinite(achieved):  # statsmodels can return NaN when the power is ~1
        achieved = _power_nct(abs(dz), n)
    return out | {"participants_needed": needed, "participants_needed_ceil": math.ceil(needed),
                  "achieved_power": achieved, "testable": True}


def _power_nct(dz: float, n: int) -> float:
    """Two-sided power of the one-sample t-test from the noncentral t distribution."""
    from scipy import stats

    crit = stats.t.ppf(1 - ALPHA / 2, n - 1)
    nc = dz * math.sqrt(n)
    return float(stats.nct.sf(crit, n - 1, nc) + stats.nct.cdf(-crit, n - 1, nc))


def drift(trials: pd.DataFrame) -> dict[str, Any]:
    """Does completion time change within a phase? Per participant, the OLS slope of
    completion time on trial number (s per 10 trials) over that phase's completed trials
    (>= 3 needed); the slopes are tested against 0 (one-sample t, Wilcoxon)."""
    done = completed(trials)
    out: dict[str, Any] = {}
    for phase in PHASES:
        slopes = []
        for _, rows in done[done["phase"] == phase].groupby("participant"):
            x, y = rows["trial"].to_numpy(float), rows["av_time"].to_numpy(float)
            if len(rows) >= 3 and np.ptp(x) > 0:
                slopes.append(10.0 * float(np.polyfit(x, y, 1)[0]))
        out[phase] = {"summary": mean_ci(slopes), **paired(slopes)}
    return out


def participant_level(run: RunData) -> dict[str, Any]:
    trials, decisions = run.trials, run.decisions
    time = completion(trials)
    return {
        "participants": int(trials["participant"].nunique()),
        "phase_tests": phase_tests(trials),
        "completion": time,
        "speed": speed(trials),
        "actions": actions(decisions, trials),
        "crashes": crashes(trials),
        "power": power(time["difference"]),
        "drift": drift(trials),
    }
