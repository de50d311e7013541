"""Study statistics of moodcross.analysis on small record tables with known answers."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from statsmodels.stats.power import TTestIndPower

from moodcross.analysis import study as analysis
from moodcross.analysis.frames import PHASE_PAIRS
from moodcross.analysis.load import load_run
from moodcross.analysis.power import power_analysis, robustness, subsample_size
from moodcross.analysis.synth import SynthEffects, write_synthetic_run
from moodcross.seeds import study_stream

NAN = float("nan")


def trials_frame(rows: list[dict]) -> pd.DataFrame:
    """Parsed trial rows; unspecified columns get harmless defaults."""
    out = []
    for i, r in enumerate(rows):
        base = {
            "participant": 0,
            "trial": i + 1,
            "block": 1,
            "song": "happy-1",
            "mood": "happy",
            "phase": "explore",
            "av_time": 15.0,
            "human_time": 15.0,
            "crashed": 0,
            "timed_out": 0,
            "av_mean_speed": 10.0,
            "human_mean_speed": 10.0,
            "reward": -15.0,
            "n_decisions": 3,
        }
        out.append(base | r)
    return pd.DataFrame(out)


def cells(values: dict[tuple[str, str], list[float]], column: str = "av_time") -> pd.DataFrame:
    """Trials of the given phase x mood cells with the given values of `column`."""
    rows = [{"phase": p, "mood": m, column: v} for (p, m), vs in values.items() for v in vs]
    return trials_frame(rows)


def test_completion_time_leaves_out_crashed_and_unfinished():
    trials = trials_frame(
        [
            {"av_time": 10.0},
            {"av_time": 12.0},
            {"av_time": NAN, "crashed": 1},
            {"av_time": NAN, "timed_out": 1},
            {
                "av_time": 11.0,
                "crashed": 1,
            },  # a crash after a recorded time still counts as crashed
        ]
    )
    c = analysis.completion_time(trials)
    assert c["by_phase"]["explore"]["n"] == 2 and c["by_phase"]["explore"]["mean"] == 11.0
    assert c["by_phase"]["aware"]["n"] == 0 and c["by_phase"]["aware"]["mean"] is None
    assert c["excluded"] == {"crashed": 2, "unfinished_not_crashed": 1}


def _spread(center: float, n: int = 30) -> list[float]:
    return list(center + np.linspace(-1.0, 1.0, n))


def test_phase_tests_find_planted_order_and_not_identical_phases():
    planted = cells(
        {
            ("explore", "happy"): _spread(30),
            ("unaware", "happy"): _spread(20),
            ("aware", "happy"): _spread(20.0),
        }
    )
    t = analysis.phase_tests(planted)
    assert set(t) == {"explore_vs_unaware", "explore_vs_aware", "unaware_vs_aware"}
    for key in ("explore_vs_unaware", "explore_vs_aware"):
        assert t[key]["welch_t"]["p_value"] < 1e-20 and t[key]["mann_whitney_u"]["p_value"] < 1e-8
        assert t[key]["welch_t"]["detail"]["difference"] == pytest.approx(10.0)
    same = t["unaware_vs_aware"]
    assert same["welch_t"]["p_value"] == pytest.approx(1.0)
    assert same["mann_whitney_u"]["p_value"] == pytest.approx(1.0, abs=1e-6)


def test_phase_tests_not_testable_for_empty_phase():
    t = analysis.phase_tests(cells({("explore", "happy"): _spread(30)}))
    assert not t["unaware_vs_aware"]["welch_t"]["testable"]
    assert not t["unaware_vs_aware"]["mann_whitney_u"]["testable"]


def test_mood_gain_and_interaction_sign():
    trials = cells(
        {
            ("unaware", "happy"): _spread(20),
            ("aware", "happy"): _spread(19.5),
            ("unaware", "sad"): _spread(22),
            ("aware", "sad"): _spread(19),
        }
    )
    m = analysis.mood_tests(trials)
    assert m["happy"]["gain"] == pytest.approx(0.5) and m["sad"]["gain"] == pytest.approx(3.0)
    assert m["sad"]["welch_t"]["p_value"] < 1e-10 and m["sad"]["welch_t"]["effect_size"] > 0
    assert m["interaction"]["estimate"] == pytest.approx(2.5)  # gain[sad] - gain[happy]
    assert m["interaction"]["p_value"] < 1e-10 and m["interaction"]["statistic"] > 0


def test_mood_interaction_reversed_when_gain_larger_under_happy():
    trials = cells(
        {
            ("unaware", "happy"): _spread(22),
            ("aware", "happy"): _spread(19),
            ("unaware", "sad"): _spread(20),
            ("aware", "sad"): _spread(19.5),
        }
    )
    inter = analysis.mood_tests(trials)["interaction"]
    assert inter["estimate"] == pytest.approx(-2.5) and inter["statistic"] < 0


def test_speed_difference_aware_minus_unaware_and_interaction():
    trials = cells(
        {
            ("unaware", "happy"): _spread(10),
            ("aware", "happy"): _spread(10.2),
            ("unaware", "sad"): _spread(9),
            ("aware", "sad"): _spread(10),
        },
        column="av_mean_speed",
    )
    s = analysis.speed(trials)
    assert s["happy"]["difference"] == pytest.approx(0.2)
    assert s["sad"]["difference"] == pytest.approx(1.0)
    assert s["sad"]["welch_t"]["effect_size"] > 0  # a = aware
    assert s["interaction"]["estimate"] == pytest.approx(0.8)  # diff[sad] - diff[happy]
    assert s["interaction"]["statistic"] > 0
    assert s["overall"]["difference"] == pytest.approx(0.6)
    assert s["happy"]["difference_se"] == pytest.approx(
        math.hypot(s["happy"]["aware"]["se"], s["happy"]["unaware"]["se"])
    )


def _decisions(spec: list[tuple[str, str, str, int]], trials: pd.DataFrame) -> pd.DataFrame:
    """spec: (model, point, action, count) rows attached to the first trial of the model's phase."""
    rows = []
    for model, point, action, count in spec:
        phase = "explore" if model == "random" else model
        trial = int(trials.loc[trials["phase"] == phase, "trial"].iloc[0])
        for _ in range(count):
            rows.append(
                {
                    "participant": 0,
                    "trial": trial,
                    "index": len(rows),
                    "point": point,
                    "action": action,
                    "model": model,
                    "time": 0.0,
                    "av_pos": 0.0,
                    "human_pos": 0.0,
                    "av_speed": 0.0,
                    "human_speed": 0.0,
                    "q_fast": NAN,
                    "q_slow": NAN,
                    "q_brake": NAN,
                }
            )
    return pd.DataFrame(rows)


@pytest.fixture
def three_trials() -> pd.DataFrame:
    return trials_frame(
        [
            {"phase": "explore", "mood": "sad"},
            {"phase": "unaware", "mood": "sad"},
            {"phase": "aware", "mood": "sad"},
        ]
    )


def test_action_frequencies_counts_shares_and_tests(three_trials):
    dec = _decisions(
        [
            ("unaware", "start", "SLOW", 60),
            ("unaware", "stopline", "FAST", 40),
            ("aware", "start", "SLOW", 20),
            ("aware", "stopline", "FAST", 60),
            ("aware", "stopline", "BRAKE", 20),
            ("random", "start", "BRAKE", 50),
        ],
        three_trials,
    )
    a = analysis.action_frequencies(dec, three_trials)
    assert a["counts"]["unaware"]["sad"] == {"SLOW": 60, "FAST": 40, "BRAKE": 0}
    assert a["counts"]["aware"]["happy"] == {"SLOW": 0, "FAST": 0, "BRAKE": 0}
    assert a["shares"]["aware"]["sad"]["BRAKE"] == pytest.approx(0.2)
    assert a["shares"]["aware"]["happy"]["SLOW"] is None
    assert a["per_action"]["SLOW"]["share_difference"] == pytest.approx(-0.4)
    assert a["per_action"]["SLOW"]["p_value"] < 1e-6
    assert a["pooled"]["p_value"] < 1e-6
    assert not a["by_mood"]["happy"]["testable"]  # no decisions under happy music
    stop = analysis.action_frequencies(dec, three_trials, point="stopline")
    assert stop["pooled_counts"]["unaware"] == {"SLOW": 0, "FAST": 40, "BRAKE": 0}
    assert stop["per_action"]["BRAKE"]["share_difference"] == pytest.approx(0.25)


def test_action_frequencies_identical_models_not_significant(three_trials):
    spec = [
        (m, "start", a, k)
        for m in ("unaware", "aware")
        for a, k in (("SLOW", 50), ("FAST", 30), ("BRAKE", 20))
    ]
    a = analysis.action_frequencies(_decisions(spec, three_trials), three_trials)
    assert a["pooled"]["p_value"] == pytest.approx(1.0)
    assert all(
        a["per_action"][x]["p_value"] == pytest.approx(1.0) for x in ("SLOW", "FAST", "BRAKE")
    )


def test_early_brake_counts_only_learned_models_at_start_and_mid(three_trials):
    dec = _decisions(
        [
            ("unaware", "start", "BRAKE", 1),
            ("unaware", "mid", "SLOW", 99),
            ("aware", "stopline", "BRAKE", 30),
            ("aware", "start", "FAST", 50),
            ("random", "start", "BRAKE", 40),
        ],
        three_trials,
    )
    e = analysis.early_brake(dec)
    assert (e["unaware"]["k"], e["unaware"]["n"]) == (1, 100)
    # 1 of 1: the Wald SE is 0, the Wilson interval is [1 / (1 + z^2), 1] = [0.2065, 1]
    assert e["unaware"]["by_point"]["start"] == pytest.approx(
        {"n": 1, "k": 1, "rate": 1.0, "se": 0.0, "ci_low": 0.20654, "ci_high": 1.0}, abs=1e-5
    )
    assert (e["aware"]["k"], e["aware"]["n"], e["aware"]["rate"]) == (0, 50, 0.0)


def test_crash_rates_and_fisher_tests():
    rows = (
        [{"phase": "unaware", "crashed": int(i < 5), "mood": "happy"} for i in range(100)]
        + [{"phase": "aware", "crashed": int(i < 25), "mood": "sad"} for i in range(100)]
        + [{"phase": "explore", "crashed": 0} for _ in range(10)]
    )
    c = analysis.crashes(trials_frame(rows))
    assert c["by_phase"]["aware"]["rate"] == 0.25 and c["by_phase"]["unaware"]["rate"] == 0.05
    assert c["by_phase"]["aware"]["se"] == pytest.approx(math.sqrt(0.25 * 0.75 / 100))
    assert c["by_phase_mood"]["aware"]["happy"]["n"] == 0
    assert c["aware_vs_unaware"]["p_value"] < 0.001
    assert c["aware_higher_one_sided"]["p_value"] < c["aware_vs_unaware"]["p_value"]
    assert c["aware_vs_unaware"]["effect_size"] == pytest.approx(0.20)
    assert not c["within_mood"]["happy"]["testable"]  # no aware trials under happy music


def test_power_analysis_matches_statsmodels_and_per_participant_count():
    trials = trials_frame(
        [
            {"participant": p, "phase": ph}
            for p in range(3)
            for ph in ("unaware", "aware")
            for _ in range(48)
        ]
    )
    welch = {"effect_size": 0.13, "detail": {"n_a": 1000, "n_b": 1000}}
    p = power_analysis(trials, welch)
    expected = TTestIndPower().solve_power(effect_size=0.13, alpha=0.05, power=0.8)
    assert p["testable"] and p["trials_per_model_per_participant"] == 48.0
    assert p["trials_needed_per_group"] == pytest.approx(expected)
    assert p["participants_needed"] == pytest.approx(expected / 48)  # paper: 19-20
    assert 19 <= p["participants_needed"] <= 20.5
    assert 0.8 < p["achieved_power"] < 0.9
    none = power_analysis(trials, {"effect_size": None, "detail": {}})
    assert not none["testable"] and none["trials_needed_per_group"] is None


@pytest.mark.parametrize(
    ("n", "k"), [(22, 16), (30, 16), (17, 16), (16, 12), (10, 7), (3, 2), (2, 2)]
)
def test_subsample_size_rule(n, k):
    assert subsample_size(n) == k


@pytest.fixture(scope="module")
def planted_run(tmp_path_factory) -> Path:
    return write_synthetic_run(tmp_path_factory.mktemp("planted") / "run", participants=8, seed=5)


def test_robustness_seeded_and_counts_reproductions(planted_run):
    run = load_run(planted_run)
    a, b = robustness(run.trials, 7), robustness(run.trials, 7)
    assert a == b
    assert a["subsample_size"] == 6 and "instead of 16" in a["note"]
    assert len(a["runs"]) == 10 and all(len(r["participants"]) == 6 for r in a["runs"])
    assert all(len(set(r["participants"])) == 6 for r in a["runs"])
    assert a["reproduced"] == sum(bool(r["reproduced"]) for r in a["runs"])
    other = robustness(run.trials, 8)
    assert [r["participants"] for r in other["runs"]] != [r["participants"] for r in a["runs"]]


def test_robustness_draws_subsample_i_from_the_keyed_subsample_stream(planted_run):
    trials = load_run(planted_run).trials
    ids = np.array(sorted(trials["participant"].unique()))
    draws = [study_stream(7, "subsample", i).choice(ids, 6, replace=False) for i in range(10)]
    expected = [sorted(int(p) for p in draw) for draw in draws]
    assert [r["participants"] for r in robustness(trials, 7)["runs"]] == expected


def test_robustness_whole_set_and_single_participant():
    trials = trials_frame(
        [
            {"participant": p, "phase": ph, "av_time": 10.0 + (ph == "unaware") + i}
            for p in range(2)
            for ph in ("unaware", "aware")
            for i in range(5)
        ]
    )
    r = robustness(trials, 0)
    assert r["subsample_size"] == 2 and "whole set" in r["note"]
    one = robustness(trials[trials["participant"] == 0], 0)
    assert one["reproduced"] is None and one["runs"] == []


@pytest.mark.slow
def test_planted_effects_found_in_synthetic_study(planted_run):
    stats = analysis.analyse(load_run(planted_run))
    assert stats["phase_tests"]["unaware_vs_aware"]["welch_t"]["detail"]["difference"] > 0
    assert stats["mood_tests"]["interaction"]["estimate"] > 0
    assert stats["speed"]["overall"]["difference"] > 0
    assert stats["early_brake"]["aware"]["k"] == 0
    assert stats["run"]["trials_by_phase"] == {"explore": 768, "unaware": 384, "aware": 384}
    assert stats["run"]["decisions_model_differs_from_phase"] == 0


@pytest.mark.slow
def test_null_effects_give_no_model_difference(tmp_path):
    run = load_run(
        write_synthetic_run(tmp_path / "null", participants=8, seed=5, effects=SynthEffects.none())
    )
    stats = analysis.analyse(run)
    # With the models identical, the planted-effect size is gone (|d| small, not p-hacked).
    assert abs(stats["phase_tests"]["unaware_vs_aware"]["welch_t"]["effect_size"]) < 0.15
    assert abs(stats["actions"]["per_action"]["FAST"]["share_difference"]) < 0.05


def test_summary_table_from_strings_and_numbers():
    raw = pd.DataFrame(
        {
            "phase": ["explore", "explore", "aware", "aware", "unaware"],
            "mood": ["happy", "happy", "sad", "sad", "happy"],
            "av_time": ["10.0", "12.0", "", 8.0, None],
            "crashed": ["0", "0", "1", 0, 0],
        }
    )
    text = analysis.summary_table(raw)
    lines = text.splitlines()
    assert "AV time" in lines[0] and "crash rate" in lines[0]
    explore = next(line for line in lines if line.startswith("explore  happy"))
    assert "11.00 +/- 1.00" in explore and "0.0%" in explore
    aware = next(line for line in lines if line.startswith("aware    sad"))
    assert "8.00" in aware and "50.0%" in aware
    assert "n/a" in next(line for line in lines if line.startswith("unaware"))
    with pytest.raises(analysis.ReportError, match="missing column 'crashed'"):
        analysis.summary_table(raw.drop(columns=["crashed"]))


def test_all_phase_pairs_covered():
    assert set(itertools.combinations(("explore", "unaware", "aware"), 2)) == set(
        PHASE_PAIRS
    )
