"""report.md's participant-level section and the learning curve's reading (formatting only)."""

from __future__ import annotations

from typing import Any

from moodcross.analysis.formatting import format_num as fn
from moodcross.analysis.markdown_tables import TEST_HEADER, figure, fp, table, test_row
from moodcross.analysis.style import ACTIONS, LABELS, MODELS, MOODS, PHASES


def ci_cell(d: dict[str, Any], fmt: str = "+.3f", scale: float = 1.0) -> str:
    if d["mean"] is None:
        return "n/a (n = 0)"

    def f(x: float | None) -> str:
        return fn(None if x is None else scale * x, fmt)

    return f"{f(d['mean'])} [{f(d['ci_low'])}, {f(d['ci_high'])}] (n = {d['n']})"


def _paired_rows(label: str, block: dict[str, Any]) -> list[list[str]]:
    return [test_row(label, block[t]) for t in ("paired_t", "wilcoxon")]


def _model(label: str, fit: dict[str, Any], unit: str) -> list[str]:
    row = test_row(f"{label} = {fn(fit['estimate'], '+.3f')} {unit}", fit)
    detail = fit["detail"]
    between, within = detail.get("participant_variance"), detail.get("residual_variance")
    if between is not None and within and between < 1e-6 * within:
        row[1] += (" [the participant variance is estimated at 0: here the model equals the "
                   "pooled OLS, no stricter than it]")
    warned = detail.get("warnings") or []
    if warned:
        row[1] += f" (optimizer warnings: {'; '.join(warned)})"
    return row


def _effect(block: dict[str, Any], name: str, unit: str, what: str) -> str:
    rows = [["both moods", ci_cell(block["difference"]["summary"])]]
    rows += [[LABELS[m], ci_cell(block["by_mood"][m]["summary"])] for m in MOODS]
    rows.append([f"{name}[sad] - {name}[happy]", ci_cell(block["mood_difference"]["summary"])])
    tests = _paired_rows(f"{what}, both moods", block["difference"])
    for m in MOODS:
        tests += _paired_rows(f"{what}, {m}", block["by_mood"][m])
    tests += _paired_rows(f"{name}[sad] - {name}[happy]", block["mood_difference"])
    tests.append(_model(f"mixed model, {what}", block["mixed_model"], unit))
    tests.append(_model(f"mixed model, interaction {name}[sad] - {name}[happy]",
                        block["interaction"], unit))
    return (
        table(["", f"{name} per participant, mean [95% CI] ({unit})"], rows)
        + "\n\n"
        + table(TEST_HEADER, tests)
    )


def _phases(pl: dict[str, Any]) -> str:
    pt = pl["phase_tests"]
    rows = [[LABELS[p], ci_cell(pt["means"][p], ".2f")] for p in PHASES]
    tests = []
    for pair in ("explore_vs_unaware", "explore_vs_aware", "unaware_vs_aware"):
        tests += _paired_rows(pair.replace("_vs_", " - "), pt[pair])
    return (
        table(["phase", "mean of the participants' mean times [95% CI] (s)"], rows)
        + "\n\n"
        + table(TEST_HEADER, tests)
    )


def _actions(pl: dict[str, Any]) -> str:
    a = pl["actions"]
    rows = [
        [x, ci_cell(a["all_points"][x]["summary"], "+.1f", 100)] for x in ACTIONS
    ]
    tests = [r for x in ACTIONS for r in _paired_rows(f"{x} share, all points",
                                                      a["all_points"][x])]
    early = [
        test_row(f"{x} share at {p}, {m}", a["early_points"][p][m][x]["paired_t"])
        for p in ("start", "mid") for m in MOODS for x in ACTIONS
    ]
    brake = [
        [LABELS[m], str(a["early_brake"][m]["participants"]),
         str(a["early_brake"][m]["participants_over_1pct"]),
         fn(None if a["early_brake"][m]["max_share"] is None
            else 100 * a["early_brake"][m]["max_share"], ".1f") + "%"]
        for m in MODELS
    ]
    return (
        table(["action", "share aware - unaware per participant, mean [95% CI] (pp)"], rows)
        + "\n\n" + table(TEST_HEADER, tests)
        + "\n\nDecision points 1-2 (Fig. 9), per point and music (paired t of the "
        "per-participant share difference aware - unaware):\n\n" + table(TEST_HEADER, early)
        + "\n\nBRAKE at decision points 1-2 per participant:\n\n"
        + table(["model", "participants", "above 1% BRAKE", "largest share"], brake)
    )


def _crashes(pl: dict[str, Any]) -> str:
    c = pl["crashes"]
    rows = [[LABELS[m], ci_cell(c["rates"][m], ".2f", 100)] for m in MODELS]
    rows.append(["aware - unaware", ci_cell(c["aware_minus_unaware"]["summary"], "+.2f", 100)])
    tests = _paired_rows("aware - unaware", c["aware_minus_unaware"])
    tests += _paired_rows("aware - unaware, H1 aware higher", c["aware_higher_one_sided"])
    return (
        table(["model", "crash rate per participant, mean [95% CI] (%)"], rows)
        + "\n\n" + table(TEST_HEADER, tests)
    )


def _power(pl: dict[str, Any]) -> str:
    p = pl["power"]
    if not p["testable"]:
        return f"Participant-level power analysis not testable: {p['reason']}."
    return (
        f"Participant-level effect size of the gain: dz = {fn(p['dz'], '.3f')} (mean / SD of "
        f"the per-participant gains). {p['test']}: power {p['power']} at alpha {p['alpha']} "
        f"needs **{p['participants_needed_ceil']} participants** "
        f"({fn(p['participants_needed'], '.1f')}); power achieved with {p['participants']}: "
        f"{fn(p['achieved_power'], '.3f')}. This is the power analysis the paper's design "
        "calls for: its unit of replication is the participant, not the trial."
    )


def drift_text(s: dict[str, Any]) -> str:
    """What the learning curve shows: the within-phase trend of each phase, tested."""
    d = s["participant_level"]["drift"]
    parts = []
    for phase in PHASES:
        t, summary = d[phase]["paired_t"], d[phase]["summary"]
        if not t["testable"]:
            parts.append(f"{LABELS[phase]}: not testable ({t['reason']})")
            continue
        trend = "changes significantly" if t["p_value"] < 0.05 else "shows no significant trend"
        parts.append(
            f"{LABELS[phase]} {trend}: {fn(summary['mean'], '+.3f')} s per 10 trials [95% CI "
            f"{fn(summary['ci_low'], '+.3f')}, {fn(summary['ci_high'], '+.3f')}], t-test p = "
            f"{fp(t['p_value'])} over {summary['n']} participants"
        )
    rows = [
        [LABELS[p], ci_cell(d[p]["summary"])] + [fp(d[p][t]["p_value"])
                                                 for t in ("paired_t", "wilcoxon")]
        for p in PHASES
    ]
    return (
        "Drift within each phase: per participant, the OLS slope of completion time on trial "
        "number over that phase's completed trials (s per 10 trials; < 0: getting faster), "
        "tested against 0 over participants (one-sample t, Wilcoxon). In this run: "
        + "; ".join(parts) + ".\n\n"
        + table(["phase", "slope, mean [95% CI] (s / 10 trials)", "t p", "Wilcoxon p"], rows)
    )


def render_participant(s: dict[str, Any]) -> list[str]:
    pl = s["participant_level"]
    return [
        "## Participant-level analysis (beyond the paper)",
        "Every comparison on one number per participant (their mean, share or rate under each "
        "condition), tested paired with the t-test and the Wilcoxon signed-rank test; "
        "completion time and speed also with a linear mixed model (random intercept per "
        f"participant). {pl['participants']} participants. This is the analysis to trust (see "
        "the claims table).",
        figure("participant_gains", "per-participant gains"),
        "### Completion time by phase",
        _phases(pl),
        "### Gain of the music-aware model (s)",
        _effect(pl["completion"], "gain", "s", "unaware - aware"),
        "### AV speed difference (m/s)",
        _effect(pl["speed"], "diff", "m/s", "aware - unaware"),
        "### Action shares",
        "Why paired shares and not a mixed logistic model: statsmodels offers no frequentist "
        "mixed logistic model, and the per-participant share difference is the quantity the "
        "paper's figures show, tested over the units actually sampled.",
        _actions(pl),
        "### Crash rates",
        _crashes(pl),
        "### Power",
        _power(pl),
    ]
