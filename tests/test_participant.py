"""Participant-level statistics on arrays and synthetic studies with known answers: a planted
effect is found, an effect carried by one participant is not (while the pooled test is
fooled), identical models are not; Wilson intervals, power, drift, the mixed model's fallback."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from moodcross.analysis import paired as paired_mod
from moodcross.analysis.formatting import format_p
from moodcross.analysis.load import load_run
from moodcross.analysis.paired import mean_ci, mixed_model, paired_t, wilcoxon
from moodcross.analysis.participant import actions, drift, participant_level, power
from moodcross.analysis.stats import wilson
from moodcross.analysis.study import phase_tests
from moodcross.analysis.synth import SynthEffects, write_synthetic_run


def _level(tmp: Path, **kw) -> dict:
    return participant_level(load_run(write_synthetic_run(tmp, **kw)))


def test_paired_t_and_wilcoxon_known_answers():
    t = paired_t([1.0, 2.0, 3.0])  # t = 2 / (1 / sqrt 3), df 2
    assert t.statistic == pytest.approx(3.4641, abs=1e-4)
    assert t.p_value == pytest.approx(0.07418, abs=1e-4)
    assert t.effect_size == pytest.approx(2.0)  # dz = mean / SD
    assert t.detail["ci_low"] == pytest.approx(2 - 4.3027 / np.sqrt(3), abs=1e-3)
    w = wilcoxon([0.0, 0.0, 1.0, 2.0, 3.0])  # zeros dropped: exact p of 3 positive ranks
    assert w.p_value == pytest.approx(0.25) and w.detail["n_zero"] == 2
    assert w.effect_size == pytest.approx(1.0)
    assert not wilcoxon([0.0, 0.0]).testable and not paired_t([2.0, 2.0]).testable
    assert paired_t([1.0, 2.0, 3.0], "greater").p_value == pytest.approx(0.07418 / 2, abs=1e-4)


def test_wilson_interval_does_not_collapse_at_zero():
    assert wilson(0, 10) == pytest.approx((0.0, 3.8415 / 13.8415), abs=1e-4)
    low, high = wilson(5, 10)
    assert low == pytest.approx(0.2366, abs=1e-4) and high == pytest.approx(0.7634, abs=1e-4)
    assert wilson(0, 0) == (None, None)


def test_p_values_are_never_printed_as_zero():
    assert format_p(0.0) == "< 1e-300" and format_p(2e-13) == "2e-13"


def test_participant_power_known_answer():
    # paired t, dz = 0.5, alpha 0.05 two-sided, power 0.8: 33.4 participants (G*Power: 34)
    out = power({"paired_t": {"effect_size": 0.5, "detail": {"n": 22}}})
    assert out["participants_needed"] == pytest.approx(33.37, abs=0.05)
    assert out["participants_needed_ceil"] == 34 and 0.5 < out["achieved_power"] < 0.7


@pytest.mark.slow
def test_planted_participant_level_effect_is_found(tmp_path):
    pl = _level(tmp_path / "run", participants=12, seed=4)
    gain = pl["completion"]["difference"]
    assert gain["paired_t"]["p_value"] < 0.01 and gain["wilcoxon"]["p_value"] < 0.01
    # planted: gain 0.5 s happy, 2.0 s sad, i.e. 1.25 s overall and +1.5 s interaction
    assert gain["summary"]["ci_low"] < 1.25 < gain["summary"]["ci_high"]
    inter = pl["completion"]["interaction"]
    assert inter["p_value"] < 0.01 and inter["estimate"] == pytest.approx(1.5, abs=0.6)
    assert pl["completion"]["mixed_model"]["estimate"] == pytest.approx(1.25, abs=0.4)
    assert pl["speed"]["difference"]["summary"]["mean"] > 0
    assert pl["power"]["testable"] and pl["power"]["participants_needed_ceil"] < 12


@pytest.mark.slow
def test_effect_of_one_participant_fools_the_pooled_test_only(tmp_path):
    fx = SynthEffects(gain_happy_s=12.0, gain_sad_s=12.0, only_participant=3)
    run = load_run(write_synthetic_run(tmp_path / "run", participants=22, seed=1, effects=fx))
    pooled = phase_tests(run.trials)["unaware_vs_aware"]["welch_t"]
    assert pooled["p_value"] < 0.01  # trials pooled: "significant"
    gain = participant_level(run)["completion"]["difference"]
    assert gain["paired_t"]["p_value"] > 0.05 and gain["wilcoxon"]["p_value"] > 0.05
    values = sorted(gain_value for gain_value in (
        r["value"] for r in participant_level(run)["completion"]["per_participant"]["all"]))
    assert values[-1] > 8 and values[-2] < 3  # one participant carries it


@pytest.mark.slow
def test_identical_models_are_not_significant(tmp_path):
    pl = _level(tmp_path / "run", participants=12, seed=5, effects=SynthEffects.none())
    c = pl["completion"]
    assert c["difference"]["paired_t"]["p_value"] > 0.05
    assert c["mixed_model"]["p_value"] > 0.05 and c["interaction"]["p_value"] > 0.05
    # each null test is "significant" 5% of the time by construction (SLOW and FAST shares
    # nearly sum to 1, so their tests go together): at most one of three studies may show a
    # significant action test
    significant = 0
    for seed in (5, 6, 7):
        run = load_run(write_synthetic_run(tmp_path / f"a{seed}", participants=12, seed=seed,
                                           effects=SynthEffects.none()))
        tests = actions(run.decisions, run.trials)["all_points"]
        significant += any(tests[a]["paired_t"]["p_value"] < 0.05 for a in tests)
    assert significant <= 1


def test_drift_finds_a_planted_trend(tmp_path):
    run = load_run(write_synthetic_run(tmp_path / "run", participants=8, seed=2))
    trials = run.trials.copy()
    aware = trials["phase"] == "aware"
    noise = np.random.default_rng(0).normal(0.0, 1.0, int(aware.sum()))
    trend = 40.0 - 0.1 * trials.loc[aware, "trial"]  # -1 s per 10 trials
    trials.loc[aware, "av_time"] = trend + noise
    d = drift(trials)
    assert d["aware"]["summary"]["mean"] == pytest.approx(-1.0, abs=0.3)
    assert d["aware"]["paired_t"]["p_value"] < 0.001
    assert d["unaware"]["paired_t"]["p_value"] > 0.001


def _nested(seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(10):
        level = rng.normal(0, 2)
        for model in ("unaware", "aware"):
            for mood in ("happy", "sad"):
                for _ in range(10):
                    effect = 1.0 if model == "unaware" else 0.0
                    rows.append({"participant": p, "model": model, "mood": mood,
                                 "av_time": 20 + level + effect + rng.normal(0, 1)})
    return pd.DataFrame(rows)


def test_mixed_model_recovers_the_fixed_effect(tmp_path):
    fit = mixed_model(_nested(0), "av_time ~ C(model) + C(mood)", "C(model)[T.unaware]")
    assert fit.testable and fit.detail["converged"] and fit.detail["method"] == "lbfgs"
    assert fit.detail["coefficient"] == pytest.approx(1.0, abs=0.3) and fit.p_value < 1e-6
    assert fit.detail["participant_variance"] == pytest.approx(4.0, rel=0.8)


def test_mixed_model_falls_back_to_clustered_ols_when_no_optimizer_converges(monkeypatch):
    monkeypatch.setattr(paired_mod, "FIT_METHODS", ())  # as if every optimizer had failed
    fit = mixed_model(_nested(0), "av_time ~ C(model) + C(mood)", "C(model)[T.unaware]")
    assert fit.testable and fit.detail["method"] == "ols-cluster" and "fallback" in fit.test
    assert fit.detail["coefficient"] == pytest.approx(1.0, abs=0.3)


def test_mixed_model_on_constant_data_is_not_testable():
    frame = _nested(0).assign(av_time=13.5)
    fit = mixed_model(frame, "av_time ~ C(model) * C(mood)", "C(model)[T.unaware]:C(mood)[T.sad]")
    assert not fit.testable and fit.reason == "all values identical"


def test_mean_ci_of_one_value_has_no_interval():
    assert mean_ci([2.0]) == {"n": 1, "mean": 2.0, "sd": None, "se": None, "ci_low": None,
                              "ci_high": None}


@pytest.mark.slow
def test_participant_rule_2_needs_the_per_participant_tests_beside_the_mixed_model(tmp_path):
    from moodcross.analysis.claims import claims
    from moodcross.analysis.study import analyse

    # A mixed model whose participant variance collapsed reports the pooled interaction; the
    # rule also asks the participants (paired t and Wilcoxon of gain[sad] - gain[happy]).
    stats = analyse(load_run(write_synthetic_run(tmp_path / "run", participants=12, seed=4)))
    completion = stats["participant_level"]["completion"]
    completion["interaction"].update(estimate=1.5, p_value=1e-7, testable=True)
    verdicts = {}
    for mood in ("happy", "sad"):  # a gain under each music, as Fig. 4's p < 0.01 asks
        completion["by_mood"][mood]["summary"]["mean"] = 1.0
        for test in ("paired_t", "wilcoxon"):
            completion["by_mood"][mood][test].update(p_value=0.001, testable=True)
    for p in (0.3, 0.009):
        for test in ("paired_t", "wilcoxon"):
            completion["mood_difference"][test].update(p_value=p, testable=True)
        verdicts[p] = next(c for c in claims(stats) if c["id"] == 2)["verdict_participant"]
    assert verdicts == {0.3: "not reproduced", 0.009: "reproduced"}
