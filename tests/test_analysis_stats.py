"""The generic tests of moodcross.analysis.stats on small arrays with known answers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from moodcross.analysis.stats import (
    chi_square,
    cohens_d,
    describe,
    fisher,
    interaction_ols,
    mann_whitney,
    proportion,
    welch,
)

RNG = np.random.default_rng(12345)


def test_describe_mean_sd_se():
    d = describe([1.0, 2.0, 3.0, 4.0, float("nan")])
    assert d["n"] == 4 and d["mean"] == 2.5
    assert d["sd"] == pytest.approx(np.std([1, 2, 3, 4], ddof=1))
    assert d["se"] == pytest.approx(d["sd"] / 2)
    assert describe([]) == {"n": 0, "mean": None, "sd": None, "se": None}
    assert describe([5.0])["sd"] is None


def test_proportion_and_binomial_se():
    p = proportion(3, 12)
    assert p["rate"] == 0.25 and p["se"] == pytest.approx(math.sqrt(0.25 * 0.75 / 12))
    assert proportion(0, 0)["rate"] is None


def test_welch_finds_planted_difference_and_matches_scipy():
    a, b = RNG.normal(20, 2, 200), RNG.normal(18, 2, 150)
    res = welch(a, b)
    ref = stats.ttest_ind(a, b, equal_var=False)
    assert res.testable and res.p_value < 1e-10
    assert res.statistic == pytest.approx(ref.statistic)
    assert res.effect_size == pytest.approx(1.0, abs=0.25)  # d = 2 / 2
    assert res.detail["difference"] == pytest.approx(a.mean() - b.mean())
    assert "Welch" in res.test


def test_welch_identical_groups_not_significant():
    a = RNG.normal(10, 1, 300)
    res = welch(a, a.copy())
    assert res.testable and res.p_value == pytest.approx(1.0) and res.effect_size == 0


@pytest.mark.parametrize(
    ("a", "b", "reason"),
    [
        ([1.0], [2.0, 3.0], "fewer than 2"),
        ([2.0, 2.0], [2.0, 2.0], "no variance"),
        ([], [], "fewer"),
    ],
)
def test_welch_not_testable(a, b, reason):
    res = welch(a, b)
    assert not res.testable and reason in res.reason and res.p_value is None
    assert not res.significant()


def test_mann_whitney_planted_and_identical():
    a, b = RNG.normal(5, 1, 80), RNG.normal(4, 1, 80)
    res = mann_whitney(a, b)
    assert res.testable and res.p_value < 1e-5 and res.effect_size > 0.3
    same = mann_whitney(a, a.copy())
    assert same.p_value == pytest.approx(1.0, abs=1e-6) and same.effect_size == pytest.approx(0)
    assert not mann_whitney([3.0, 3.0], [3.0]).testable
    assert not mann_whitney([], [1.0]).testable


def test_rank_biserial_extremes():
    assert mann_whitney([10.0, 11.0, 12.0], [1.0, 2.0, 3.0]).effect_size == pytest.approx(1.0)
    assert mann_whitney([1.0, 2.0, 3.0], [10.0, 11.0, 12.0]).effect_size == pytest.approx(-1.0)


def test_cohens_d_known_value():
    assert cohens_d(np.array([1.0, 2.0, 3.0]), np.array([3.0, 4.0, 5.0])) == pytest.approx(-2.0)


def _cells(means: dict[tuple[str, str], float], n: int = 40, sd: float = 1.0) -> pd.DataFrame:
    rows = []
    for (model, mood), mu in means.items():
        noise = RNG.normal(0, sd, n)
        rows += [{"model": model, "mood": mood, "y": mu + e} for e in noise - noise.mean() + 0]
    return pd.DataFrame(rows)


def test_interaction_coefficient_is_difference_of_gains():
    means = {
        ("unaware", "happy"): 20.0,
        ("aware", "happy"): 19.5,
        ("unaware", "sad"): 22.0,
        ("aware", "sad"): 19.0,
    }
    frame = _cells(means)
    res = interaction_ols(frame, "y")
    gain = lambda m: means[("unaware", m)] - means[("aware", m)]  # noqa: E731
    assert res.testable
    assert res.detail["coefficient"] == pytest.approx(gain("sad") - gain("happy"))  # 2.5
    assert res.p_value < 1e-10 and res.statistic > 0


def test_interaction_absent_is_not_significant():
    means = {
        ("unaware", "happy"): 20.0,
        ("aware", "happy"): 19.0,
        ("unaware", "sad"): 22.0,
        ("aware", "sad"): 21.0,
    }
    res = interaction_ols(_cells(means), "y")
    assert res.testable and res.detail["coefficient"] == pytest.approx(0.0, abs=1e-9)
    assert res.p_value > 0.99


def test_interaction_not_testable_with_empty_cell_or_no_variance():
    frame = _cells({("unaware", "happy"): 1.0, ("aware", "happy"): 2.0, ("unaware", "sad"): 3.0})
    assert "empty" in interaction_ols(frame, "y").reason
    const = pd.DataFrame(
        {"model": ["unaware", "aware"] * 4, "mood": ["happy"] * 4 + ["sad"] * 4, "y": [1.0] * 8}
    )
    assert not interaction_ols(const, "y").testable


def test_chi_square_planted_and_identical_rows():
    planted = chi_square(
        [[80, 20, 0], [40, 60, 0]], ["unaware", "aware"], ["SLOW", "FAST", "BRAKE"]
    )
    assert planted.testable and planted.p_value < 1e-6
    assert planted.detail["dropped_empty"] == ["BRAKE"]  # an all-zero column is dropped
    assert "Yates" in planted.test  # 2x2 after dropping
    same = chi_square([[30, 30, 40], [30, 30, 40]], ["unaware", "aware"], ["SLOW", "FAST", "BRAKE"])
    assert same.testable and same.p_value == pytest.approx(1.0) and same.effect_size == 0
    assert not chi_square([[10, 0], [5, 0]], ["u", "a"], ["x", "y"]).testable


def test_fisher_one_and_two_sided():
    two = fisher(20, 100, 5, 100)
    one = fisher(20, 100, 5, 100, "greater")
    assert two.p_value < 0.01 and one.p_value < two.p_value
    assert two.effect_size == pytest.approx(0.15)
    assert fisher(5, 100, 20, 100, "greater").p_value > 0.99  # lower rate: never "higher"
    assert fisher(0, 50, 0, 50).p_value == pytest.approx(1.0)
    assert not fisher(1, 0, 1, 10).testable


def test_results_are_plain_dicts():
    d = welch([1.0, 2.0, 3.0], [2.0, 3.0, 4.0]).to_dict()
    assert set(d) >= {"test", "statistic", "p_value", "effect_size", "effect_size_name", "testable"}
