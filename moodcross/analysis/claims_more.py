"""Claims 8 (Fig. 7, the intersection point) and 9 (Sec. IV-C / Fig. 8, crash rates alike in
every phase and music), pooled and at participant level, and the multiple-testing and power
statements of the absence claims (5, 7, 9).

Same conventions as `claims` (fixed rules, the order `verdicts.ORDER`, thresholds
`music.THRESHOLDS`). An absence claim ("no difference") is decided on Holm-adjusted p-values
over its family of tests, and reports the smallest effect the family would have found with
power 0.8 at Holm's strictest step (alpha / number of tests), so a "reproduced" that comes
from too little data can be seen as such.
"""

from __future__ import annotations

from typing import Any

from moodcross.analysis.formatting import format_p as _p
from moodcross.analysis.load import MOODS, PHASES
from moodcross.analysis.multiple import POWER, holm, min_detectable_dz, min_detectable_w
from moodcross.analysis.music import THRESHOLDS
from moodcross.analysis.stats import ALPHA

PAPER_MORE: dict[int, list[tuple[str, str]]] = {
    8: [
        (
            "Sec. IV-B",
            "there were statistically significant differences in all three actions at the "
            "third (intersection) decision point",
        ),
        (
            "Sec. IV-B",
            "the music-aware model brakes significantly more often than the music-unaware "
            "model",
        ),
    ],
    9: [
        ("Sec. IV", "we later show crash rates are about the same for all conditions"),
        ("Sec. IV-C", "Though the results are not statistically significant"),
    ],
}
CLAIMS_MORE = {
    8: "at the intersection, within each music, the models differ in all three actions; the "
       "aware model brakes more",
    9: "crash rates about the same in every phase and music condition",
}
FIGURES_MORE = {8: "fig7_stopline_actions.png", 9: "fig8_crash_rates.png"}
HOLM = (f"Holm-adjusted p < {ALPHA} over the family decides; power: the smallest effect the "
        f"family finds with power {POWER} at Holm's strictest step (alpha / tests)")

RULES_MORE = {
    8: (
        "data: both learned models have decisions at the intersection point under both moods; "
        "direction: under each music the aware share of BRAKE is higher; reproduced iff under "
        "each music each of the three 2x2 chi-square tests (that action vs other x model) has "
        "p < 0.05"
    ),
    9: (
        "data: every phase has trials under both moods; reproduced iff none of the 4 tests "
        "(phase x crashed 3x2 chi-square; sad vs happy Fisher exact within each phase) has a "
        f"Holm-adjusted p < 0.05 ({HOLM}, as Cohen's w)"
    ),
}
RULES_MORE_PARTICIPANT = {
    8: (
        "data: >= 2 participants with intersection decisions of both models under each music; "
        "direction: under each music the mean per-participant BRAKE share difference (aware - "
        "unaware) is > 0; reproduced iff under each music the paired t-test of each of the "
        "three share differences has p < 0.05"
    ),
    9: (
        "data: >= 2 participants with trials of every phase under both moods; reproduced iff "
        "none of the 6 paired t-tests of per-participant crash-rate differences (each pair of "
        "phases; sad - happy within each phase) has a Holm-adjusted p < 0.05 ("
        f"{HOLM}, as Cohen's dz); a test that cannot run because every participant's "
        "difference is the same counts as a difference iff that difference is not 0"
    ),
}


def _w(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def family(tests: dict[str, dict[str, Any]], n_for, kind: str) -> dict[str, Any]:  # noqa: ANN001
    """Holm over `tests` (name -> test dict); `n_for(name, test)` gives the sample size of the
    power statement; `kind` "w" (chi-square/Fisher, df in the test's detail) or "dz"."""
    names = list(tests)
    adjusted = holm([tests[k]["p_value"] if tests[k]["testable"] else None for k in names])
    m = max(1, len(names))
    step = ALPHA / m
    detectable = {}
    for k in names:
        n = n_for(k, tests[k])
        if kind == "dz":
            detectable[k] = min_detectable_dz(n, step)
        else:
            detectable[k] = min_detectable_w(n, int(tests[k]["detail"].get("dof") or 1), step)
    rejected = [k for k, p in zip(names, adjusted, strict=True) if p is not None and p < ALPHA]
    smallest = min((p for p in adjusted if p is not None), default=None)
    return {"tests": names, "adjusted_p": dict(zip(names, adjusted, strict=True)),
            "rejected": rejected, "smallest_adjusted_p": smallest, "alpha_step": step,
            "power": POWER, "detectable": detectable, "effect_size_name": kind}


def _detectable_text(f: dict[str, Any]) -> str:
    values = [v for v in f["detectable"].values() if v is not None]
    if not values:
        return "power: n/a"
    # no "|": the value lands in a markdown table cell
    name = "Cohen's w" if f["effect_size_name"] == "w" else "Cohen's dz (either sign)"
    span = _w(min(values)) if min(values) == max(values) else f"{_w(min(values))}-{_w(max(values))}"
    return f"detectable with power {POWER} at alpha {f['alpha_step']:.2g}: {name} >= {span}"


def _stopline_pooled(s: dict[str, Any]) -> tuple[bool, bool, bool]:
    a = s["stopline_actions"]
    data = all(sum(a["counts"][model][m].values()) > 0 for model in ("unaware", "aware")
               for m in MOODS)
    tests = [a["per_action_by_mood"][m][x] for m in MOODS for x in ("SLOW", "FAST", "BRAKE")]
    return data, all(t["testable"] for t in tests), all(
        t["p_value"] is not None and t["p_value"] < THRESHOLDS[8] for t in tests if t["testable"])


def claim8(s: dict[str, Any], music: dict[str, Any]) -> tuple[tuple[bool, bool, bool, bool], str]:
    """(data, direction, testable, significant) and the observed text, pooled."""
    data, testable, significant = _stopline_pooled(s)
    text = "; ".join(f"{m}: {music[m]['text']} (largest p = {_p(music[m]['largest_p'])})"
                     for m in MOODS)
    return (data, music["holds_under_each"], testable, significant and testable), (
        "aware - unaware share at the intersection, " + text)


def claim8_participant(s: dict[str, Any], music: dict[str, Any]
                       ) -> tuple[tuple[bool, bool, bool, bool], str]:
    st = s["participant_level"]["actions"]["stopline"]
    tests = [st[m][x]["paired_t"] for m in MOODS for x in ("SLOW", "FAST", "BRAKE")]
    data = all(int(t["detail"].get("n") or 0) >= 2 for t in tests)
    testable = all(t["testable"] for t in tests)
    significant = testable and all(t["p_value"] < THRESHOLDS[8] for t in tests)
    text = "; ".join(f"{m}: {music[m]['text']} (largest paired p = "
                     f"{_p(music[m]['largest_p'])})" for m in MOODS)
    return (data, music["holds_under_each"], testable, significant), (
        "aware - unaware share per participant at the intersection, " + text)


def _no_difference(test: dict[str, Any], adjusted: float | None) -> bool:
    if test["testable"]:
        return adjusted is None or adjusted >= ALPHA
    mean = test["detail"].get("mean")  # paired test: every difference the same
    return mean is None or mean == 0


def claim9(s: dict[str, Any]) -> tuple[bool, bool, str, dict[str, Any]]:
    """(data, no difference, text, family) pooled."""
    c = s["crashes"]
    tests = {"phases": c["phases_chi2"]} | {
        f"{p}_sad_vs_happy": c["mood_by_phase"][p] for p in PHASES}
    data = all(c["by_phase_mood"][p][m]["n"] > 0 for p in PHASES for m in MOODS)

    def n_for(name: str, t: dict[str, Any]) -> int:
        if name == "phases":
            return sum(c["by_phase"][p]["n"] for p in PHASES)
        return int(t["detail"]["n_a"] + t["detail"]["n_b"])

    f = family(tests, n_for, "w")
    none = data and all(_no_difference(tests[k], f["adjusted_p"][k]) for k in tests)
    rate = lambda d: "n/a" if d["rate"] is None else f"{100 * d['rate']:.1f}%"  # noqa: E731
    text = (
        "crash rate " + ", ".join(f"{p} {rate(c['by_phase'][p])}" for p in PHASES)
        + "; happy / sad " + ", ".join(
            f"{p} {rate(c['by_phase_mood'][p]['happy'])} / {rate(c['by_phase_mood'][p]['sad'])}"
            for p in PHASES)
        + f"; {len(f['rejected'])} of {len(tests)} tests with Holm p < {ALPHA} (smallest "
        f"{_p(f['smallest_adjusted_p'])}; phase test p = {_p(c['phases_chi2']['p_value'])}); "
        + _detectable_text(f)
    )
    return data, none, text, f


def claim9_participant(s: dict[str, Any]) -> tuple[bool, bool, str, dict[str, Any]]:
    fam = s["participant_level"]["crashes"]["family"]
    tests = {k: v["paired_t"] for k, v in fam.items()}
    ns = [int(v["summary"]["n"]) for v in fam.values()]
    data = min(ns, default=0) >= 2
    f = family(tests, lambda k, t: int(fam[k]["summary"]["n"]), "dz")
    none = data and all(_no_difference(tests[k], f["adjusted_p"][k]) for k in tests)
    text = (
        "per-participant crash-rate differences (pp): " + ", ".join(
            f"{k.replace('_vs_', ' - ').replace('_sad - happy', ' sad - happy')} "
            + ("n/a" if fam[k]["summary"]["mean"] is None
               else f"{100 * fam[k]['summary']['mean']:+.2f}")
            for k in fam)
        + f"; {len(f['rejected'])} of {len(tests)} paired tests with Holm p < {ALPHA} "
        f"(smallest {_p(f['smallest_adjusted_p'])}); " + _detectable_text(f)
    )
    return data, none, text, f


def claim7_family(s: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """Holm and power of pooled claim 7 (4 chi-square tests at points start, mid x music)."""
    early = s["early_actions"]
    tests = {f"{p}/{m}": early[p]["by_mood"][m] for p in ("start", "mid") for m in MOODS}

    def n_for(name: str, t: dict[str, Any]) -> int:
        p, m = name.split("/")
        return sum(sum(early[p]["counts"][model][m].values()) for model in ("unaware", "aware"))

    f = family(tests, n_for, "w")
    return f, _detectable_text(f)


def claim7_participant_family(s: dict[str, Any]) -> tuple[dict[str, Any], str]:
    early = s["participant_level"]["actions"]["early_points"]
    tests = {f"{p}/{m}/{x}": early[p][m][x]["paired_t"] for p in ("start", "mid")
             for m in MOODS for x in ("SLOW", "FAST", "BRAKE")}
    f = family(tests, lambda k, t: int(t["detail"].get("n") or 0), "dz")
    return f, _detectable_text(f)
