"""The claims table: each finding of the paper, this run's figure and a verdict.

Every verdict follows a fixed rule, written here and in docs/report.md, that looks only at the
test results in the statistics dict (directions of means/shares and p-values against fixed
thresholds). Verdicts: "reproduced", "not reproduced", "not testable here" (the data a rule
needs are missing, e.g. a phase without completed trials).
"""

from __future__ import annotations

from typing import Any

REPRODUCED, NOT_REPRODUCED, NOT_TESTABLE = "reproduced", "not reproduced", "not testable here"
EARLY_BRAKE_MAX = 0.01

PAPER: dict[int, list[tuple[str, str]]] = {  # (where in the paper, verbatim words)
    1: [
        (
            "Sec. IV-A",
            "both learned models improved over random exploration [...] the "
            "music-aware model did significantly better than the music-unaware model",
        ),
        (
            "Fig. 3",
            "Results are statistically significant using both an unpaired t-test and a "
            "nonparametric Mann-Whitney u-test across all condition pairs with p << 0.001.",
        ),
    ],
    2: [
        (
            "Sec. IV-A",
            "we can clearly see the difference in performance is much greater in the "
            "sad case, implying that the music-aware model was able to take better advantage "
            "of the participants' slower-on-average driving under this condition",
        )
    ],
    3: [
        (
            "Sec. IV-A",
            "while the music model leads to the autonomous vehicle driving faster on "
            "average, the effect is statistically significantly greater in the sad music condition "
            "relative to the happy music condition",
        )
    ],
    4: [
        (
            "Sec. IV-B",
            "the music-aware model uses substantially fewer SLOW actions and "
            "substantially more FAST actions than the music-aware [sic] model",
        ),
        (
            "Sec. IV-B",
            "the likelihood of braking actually goes up in the music-aware vs. the "
            "music-unaware model",
        ),
    ],
    5: [
        (
            "Sec. IV-B",
            "neither model took the BRAKE action in the first and second decision "
            "points after learning, as expected",
        )
    ],
    6: [
        (
            "Sec. IV",
            "while maintaining a crash rate at least as low as that of the music-unaware model",
        ),
        (
            "Sec. IV-C",
            "Though the results are not statistically significant, they are "
            "sufficient to assuage the suspicion that the music-aware model did better than the "
            "music-unaware model with respect to average completion time merely by driving "
            "recklessly",
        ),
    ],
}

RULES = {
    1: (
        "reproduced iff mean completion time explore > unaware > aware and all six tests "
        "(Welch t and Mann-Whitney U for each of the 3 phase pairs) have p < 0.001"
    ),
    2: (
        "reproduced iff the OLS interaction estimate gain[sad] - gain[happy] > 0 "
        "(gain = unaware mean - aware mean) with two-sided p < 0.05"
    ),
    3: (
        "reproduced iff aware - unaware mean speed > 0 over both moods with Welch p < 0.05 and "
        "Mann-Whitney p < 0.05, and the OLS interaction diff[sad] - diff[happy] > 0 with p < 0.05"
    ),
    4: (
        "reproduced iff, over all decisions of the two learned models, the aware share of SLOW is "
        "lower and of FAST and BRAKE higher, each with a 2x2 chi-square (action vs other x model) "
        "p < 0.05; not testable iff a model has no decisions"
    ),
    5: (
        f"reproduced iff for each learned model the BRAKE share at decision points start and "
        f"mid is <= {EARLY_BRAKE_MAX:.0%}; not testable iff a model has no such decisions"
    ),
    6: (
        "reproduced iff the aware crash rate is not significantly higher than the unaware one: "
        "one-sided Fisher exact test (H1: aware higher) p >= 0.05; not testable iff a model has "
        "no trials"
    ),
}

CLAIMS = {
    1: "aware faster than unaware faster than exploration",
    2: "the aware model's gain is larger under sad music",
    3: "the aware model drives faster, more so under sad music",
    4: "fewer SLOW and more FAST and BRAKE actions for the aware model",
    5: "no BRAKE at decision points 1-2 after learning",
    6: "crash rate not higher for the aware model",
}

FIGURES = {
    1: "fig3_completion_by_phase.png",
    2: "fig4_completion_by_mood.png",
    3: "fig5_speed_difference.png",
    4: "fig6_action_frequencies.png",
    5: None,
    6: "fig8_crash_rates.png",
}


def _p(p: float | None) -> str:
    if p is None:
        return "n/a"
    return f"{p:.2g}" if p < 0.001 else f"{p:.3f}"


def _num(x: float | None, fmt: str = ".2f") -> str:
    return "n/a" if x is None else format(x, fmt)


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}%"


def _verdict(testable: bool, passed: bool) -> str:
    if not testable:
        return NOT_TESTABLE
    return REPRODUCED if passed else NOT_REPRODUCED


def _claim1(s: dict[str, Any]) -> tuple[str, str]:
    tests = [t for pair in s["phase_tests"].values() for t in pair.values()]
    means = {
        p: s["completion_time"]["by_phase"][p]["mean"] for p in ("explore", "unaware", "aware")
    }
    testable = all(t["testable"] for t in tests)
    ordered = testable and means["explore"] > means["unaware"] > means["aware"]
    largest = max((t["p_value"] for t in tests if t["p_value"] is not None), default=None)
    passed = ordered and all(t["p_value"] < 0.001 for t in tests)
    text = (
        f"mean time explore {_num(means['explore'])} s, unaware {_num(means['unaware'])} s, "
        f"aware {_num(means['aware'])} s; largest of 6 p = {_p(largest)}"
    )
    return _verdict(testable, passed), text


def _interaction(inter: dict[str, Any], unit: str) -> tuple[bool, bool, str]:
    ok = inter["testable"]
    passed = ok and inter["estimate"] > 0 and inter["p_value"] < 0.05
    return (
        ok,
        passed,
        f"interaction {_num(inter['estimate'], '+.3f')} {unit}, p = {_p(inter['p_value'])}",
    )


def _claim2(s: dict[str, Any]) -> tuple[str, str]:
    m = s["mood_tests"]
    ok, passed, text = _interaction(m["interaction"], "s")
    text = (
        f"gain (unaware - aware) happy {_num(m['happy']['gain'], '+.2f')} s, sad "
        f"{_num(m['sad']['gain'], '+.2f')} s; {text}"
    )
    return _verdict(ok, passed), text


def _claim3(s: dict[str, Any]) -> tuple[str, str]:
    sp = s["speed"]
    overall = sp["overall"]
    w, u = overall["welch_t"], overall["mann_whitney_u"]
    ok_i, passed_i, text = _interaction(sp["interaction"], "m/s")
    ok = ok_i and w["testable"] and u["testable"]
    faster = ok and overall["difference"] > 0 and w["p_value"] < 0.05 and u["p_value"] < 0.05
    text = (
        f"aware - unaware speed {_num(overall['difference'], '+.3f')} m/s (Welch p = "
        f"{_p(w['p_value'])}, MWU p = {_p(u['p_value'])}); happy "
        f"{_num(sp['happy']['difference'], '+.3f')}, "
        f"sad {_num(sp['sad']['difference'], '+.3f')} m/s; {text}"
    )
    return _verdict(ok, faster and passed_i), text


def _claim4(s: dict[str, Any]) -> tuple[str, str]:
    a = s["actions"]
    ok = all(sum(a["pooled_counts"][m].values()) > 0 for m in ("unaware", "aware"))
    want = {"SLOW": -1, "FAST": +1, "BRAKE": +1}
    parts, passed = [], ok
    for action, sign in want.items():
        res = a["per_action"][action]
        diff = res["share_difference"]
        good = diff is not None and sign * diff > 0 and res["testable"] and res["p_value"] < 0.05
        passed = passed and good
        pp = _num(None if diff is None else 100 * diff, "+.1f")
        parts.append(f"{action} {pp} pp (p = {_p(res['p_value'])})")
    return _verdict(ok, passed), "aware - unaware share: " + ", ".join(parts)


def _claim5(s: dict[str, Any]) -> tuple[str, str]:
    e = s["early_brake"]
    ok = all(e[m]["n"] > 0 for m in ("unaware", "aware"))
    passed = ok and all(e[m]["rate"] <= EARLY_BRAKE_MAX for m in ("unaware", "aware"))
    text = "; ".join(
        f"{m} {e[m]['k']}/{e[m]['n']} BRAKE ({_pct(e[m]['rate'])})" for m in ("unaware", "aware")
    )
    return _verdict(ok, passed), "at start/mid: " + text


def _claim6(s: dict[str, Any]) -> tuple[str, str]:
    c = s["crashes"]
    one = c["aware_higher_one_sided"]
    ok = one["testable"]
    passed = ok and one["p_value"] >= 0.05
    rate = {p: _pct(c["by_phase"][p]["rate"]) for p in ("unaware", "aware")}
    text = (
        f"crash rate unaware {rate['unaware']}, aware {rate['aware']}; one-sided Fisher "
        f"p = {_p(one['p_value'])} (two-sided p = {_p(c['aware_vs_unaware']['p_value'])})"
    )
    return _verdict(ok, passed), text


def claims(stats: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per paper finding: id, claim, paper quote, figure, this run's numbers, verdict."""
    deciders = {1: _claim1, 2: _claim2, 3: _claim3, 4: _claim4, 5: _claim5, 6: _claim6}
    rows = []
    for i, decide in deciders.items():
        verdict, observed = decide(stats)
        paper = [{"where": where, "quote": quote} for where, quote in PAPER[i]]
        rows.append(
            {
                "id": i,
                "claim": CLAIMS[i],
                "paper": paper,
                "figure": FIGURES[i],
                "observed": observed,
                "verdict": verdict,
                "rule": RULES[i],
            }
        )
    return rows
