"""Closed-loop checks of the mood driver against a scripted AV on the point-mass crossing.

A unit test of the driver, not of the world: `drivers.testing` moves both cars as point
masses (accel 3, decel 6 m/s^2) on the 160 m crossing's nominal geometry (`crossing-v1`).
The driver is `mood-v1`, the values of moodcross 0.1, and the last tests pin the pattern
those values were tuned to give (docs/drivers.md, "Calibration"): under sad music a FAST AV
is safe, under happy music it risks a crash, so knowing the music pays most under sad music.
The current `mood` driver is not tuned to give it: the study measures what it gives.
"""

from __future__ import annotations

import numpy as np
import pytest

from drivers.base import Mood
from drivers.mood import make_mood_v1_driver
from drivers.testing import ScriptedAV, run_trial

PARTICIPANTS = 30
TRIALS = 6


def outcomes(plan: str, participants: int = PARTICIPANTS, trials: int = TRIALS):
    """{mood: [[Outcome per trial] per participant]} with keyed, mood-independent seeds."""
    out: dict[Mood, list] = {m: [] for m in Mood}
    for p in range(participants):
        driver = make_mood_v1_driver({}, np.random.default_rng([2024, p]))
        for m in Mood:
            out[m].append(
                [
                    run_trial(driver, m, np.random.default_rng([2024, p, k]), ScriptedAV(plan))
                    for k in range(trials)
                ]
            )
    return out


def crash_rate(runs) -> float:
    return float(np.mean([o.crashed for person in runs for o in person]))


def first_rate(runs) -> float:
    return float(np.mean([o.human_first for person in runs for o in person]))


def av_reward(runs) -> float:
    """The paper's episode reward, -t - 100 * crashed, averaged."""
    return float(
        np.mean([-(o.av_time or 60.0) - 100.0 * o.crashed for person in runs for o in person])
    )


# Not against an AV that stays FAST: it reaches the crossing with the (fast) happy drivers,
# who then have to stop for it, while the slower sad drivers arrive after it has passed.
@pytest.mark.parametrize("plan", ["SSF", "FSF"])
def test_sad_participants_take_longer_than_happy_ones(plan):
    out = outcomes(plan)
    slower = 0
    for happy, sad in zip(out[Mood.HAPPY], out[Mood.SAD], strict=True):
        th = [o.human_time for o in happy if not o.crashed]
        ts = [o.human_time for o in sad if not o.crashed]
        assert ts, "every participant finishes under sad music"
        slower += bool(th) and np.mean(ts) > np.mean(th)
    assert slower >= 0.8 * PARTICIPANTS, f"only {slower}/{PARTICIPANTS} slower under sad music"


def test_under_sad_music_the_human_yields_to_a_fast_av():
    out = outcomes("FFF")
    assert crash_rate(out[Mood.SAD]) <= 0.01
    assert first_rate(out[Mood.SAD]) <= 0.02


def test_under_happy_music_a_fast_av_risks_a_crash():
    out = outcomes("FFF")
    assert crash_rate(out[Mood.HAPPY]) >= 0.05
    assert crash_rate(out[Mood.HAPPY]) > crash_rate(out[Mood.SAD]) + 0.04


def test_under_happy_music_the_human_goes_first_before_a_slow_av():
    out = outcomes("SSF")
    assert first_rate(out[Mood.HAPPY]) >= 0.9
    assert first_rate(out[Mood.HAPPY]) > first_rate(out[Mood.SAD]) + 0.3
    assert crash_rate(out[Mood.HAPPY]) == 0.0


def test_knowing_the_music_pays_for_a_fixed_plan_most_under_sad_music():
    plans = ["FFF", "FSF", "SFF", "SSF"]
    reward = {plan: outcomes(plan, participants=20, trials=4) for plan in plans}
    value = {plan: {m: av_reward(reward[plan][m]) for m in Mood} for plan in plans}
    blind = max(plans, key=lambda p: value[p][Mood.HAPPY] + value[p][Mood.SAD])
    gain = {m: max(value[p][m] for p in plans) - value[blind][m] for m in Mood}
    assert max(plans, key=lambda p: value[p][Mood.SAD]) == "FFF"
    assert gain[Mood.SAD] >= 2.0
    assert gain[Mood.SAD] > gain[Mood.HAPPY]
