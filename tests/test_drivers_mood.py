"""The mood driver: traits, the music's shift, and its behaviour at the crossing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drivers.base import BRAKE, CommandKind, DriverView, Mood
from drivers.mood import MoodDriver, Wish, make_mood_driver
from drivers.testing import Crossing, ScriptedAV, run_trial
from drivers.traits import MoodParams, Traits, draw_traits, shift

P = MoodParams()


def person(**changes) -> MoodDriver:
    """A mid-population participant (fully sensitive unless told otherwise)."""
    base = Traits(
        cruise_share=0.75,
        accel=2.3,
        accepted_gap=2.0,
        hesitation=1.2,
        reaction_delay=0.7,
        sensitivity=1.0,
    )
    return MoodDriver(dataclasses.replace(base, **changes), P)


LIMIT = 16.67  # m/s, the shipped crossing's lanes


def view(t=0.0, x=-100.0, v=0.0, xo=-100.0, vo=0.0, crossed=False,
         limit=LIMIT) -> DriverView:
    return DriverView(t, 0.1, x, v, xo, vo, 160.0, x + 100.0, -7.0, 6.1, crossed, False, limit)


def test_same_seed_same_traits_and_different_seed_different_traits():
    a = make_mood_driver({}, np.random.default_rng(7)).traits
    b = make_mood_driver({}, np.random.default_rng(7)).traits
    c = make_mood_driver({}, np.random.default_rng(8)).traits
    assert a == b
    assert a != c


def test_population_varies_and_stays_in_physical_ranges():
    ts = [draw_traits(P, np.random.default_rng(s)) for s in range(300)]
    cruise = np.array([t.cruise_share for t in ts]) * LIMIT
    sens = np.array([t.sensitivity for t in ts])
    mean, sd = P.cruise_share_mean * LIMIT, P.cruise_share_sd * LIMIT
    assert abs(cruise.mean() - mean) < 0.3 * sd + 0.1 and cruise.std() > 0.7 * sd
    assert cruise.min() > 0 and cruise.max() <= 0.96 * LIMIT + 1e-9
    assert all(t.accel > 0 and t.accepted_gap > 0 and t.hesitation > 0 for t in ts)
    assert all(0 <= s <= 1 for s in sens)
    assert (sens < 0.35).mean() > 0.03, "some people should be barely affected by music"


@pytest.mark.parametrize("seed", range(20))
def test_sad_cruises_slower_waits_for_larger_gaps_and_hesitates_longer(seed):
    traits = draw_traits(P, np.random.default_rng(seed))
    z = tuple(np.random.default_rng(100 + seed).standard_normal(3))
    happy, sad = shift(traits, P, Mood.HAPPY, z=z), shift(traits, P, Mood.SAD, z=z)
    assert sad.cruise_share < happy.cruise_share
    assert sad.accepted_gap > happy.accepted_gap
    assert sad.hesitation > happy.hesitation


def test_default_mood_effect_size_for_a_fully_sensitive_person():
    t = person().traits
    happy, sad = shift(t, P, Mood.HAPPY), shift(t, P, Mood.SAD)
    # the documented sizes at music_effect = 1 for s = 1: speed x(1 -/+ 0.16), gap and
    # hesitation x(1 +/- 0.6) and x(1 +/- 0.5)
    assert sad.cruise_share / happy.cruise_share == pytest.approx(0.84 / 1.16)
    assert sad.accepted_gap / happy.accepted_gap == pytest.approx(1.6 / 0.4)
    assert sad.hesitation / happy.hesitation == pytest.approx(1.5 / 0.5)


def test_an_insensitive_person_is_not_moved_by_music():
    t = person(sensitivity=0.0).traits
    assert shift(t, P, Mood.HAPPY) == shift(t, P, Mood.SAD)


def test_trials_vary_but_mood_does_not_change_the_random_stream():
    d = person()
    d.reset(mood=Mood.SAD, rng=np.random.default_rng(1))
    first = d.trial
    d.reset(mood=Mood.SAD, rng=np.random.default_rng(2))
    assert d.trial != first, "the driver must not be deterministic given the mood"
    states = []
    for mood in Mood:
        rng = np.random.default_rng(5)
        d.reset(mood=mood, rng=rng)
        states.append(rng.bit_generator.state)
    assert states[0] == states[1]
    with pytest.raises(Exception, match="unknown mood 'angry'"):
        d.reset(mood="angry", rng=np.random.default_rng(0))


def test_accelerates_towards_its_cruise_speed_at_its_own_rate():
    d = person(accel=2.0)
    d.reset(mood=Mood.HAPPY, rng=np.random.default_rng(0))
    cmd = d.act(view(v=0.0))
    assert cmd.kind is CommandKind.FORWARD and cmd.speed == pytest.approx(0.2)
    cruise = d.trial.cruise_share * LIMIT
    cmd = d.act(view(t=3.0, x=-90.0, v=cruise, xo=-100.0))
    assert cmd.speed == pytest.approx(cruise)


def test_yields_to_a_fast_approaching_av_and_goes_behind_it():
    # AV 35 m out at 14 m/s (2.4 s away); the human, 40 m out at 10 m/s, needs ~3.7 s to clear
    c = Crossing(human_start=-40.0, human_speed0=10.0, av_start=-35.0, av_speed0=14.0)
    for mood in Mood:
        d = person()
        out = run_trial(d, mood, np.random.default_rng(0), ScriptedAV("K"), c, record=True)
        assert not out.crashed and not out.human_first
        when_av_clear = next(r for r in out.trace if r[3] >= c.clear)
        assert when_av_clear[1] <= c.stopline, "held back before its stop line"
        assert min(r[2] for r in out.trace) < 6.0, "slowed down for the AV"
        assert out.human_time is not None, "and then finished its route"


def test_goes_when_the_av_brakes_for_it_but_not_when_it_keeps_coming():
    # Both 40 m out: a fully moved happy driver (accepted gap ~0.2 s) would race the AV here,
    # so this checks the reaction logic on a participant whom the music moves half as much.
    c = Crossing(human_start=-40.0, human_speed0=10.0, av_start=-40.0, av_speed0=14.0)
    d = person(sensitivity=0.5)
    braking = run_trial(
        d, Mood.HAPPY, np.random.default_rng(0), ScriptedAV("K", decel_at=-40.0), c, record=True
    )
    assert braking.human_first and not braking.crashed
    assert min(r[2] for r in braking.trace) > 8.0, "it did not have to stop"
    coming = run_trial(d, Mood.HAPPY, np.random.default_rng(0), ScriptedAV("K"), c)
    assert not coming.human_first and not coming.crashed


def test_goes_when_the_av_is_stopped_after_a_hesitation_that_music_lengthens():
    starts = {}
    for mood in Mood:
        d = person(reaction_delay=0.5, hesitation=2.0)
        d.reset(mood=mood, rng=np.random.default_rng(0))
        # waiting at the stop line; the AV stands still 15 m from the conflict point from t=1
        t, moved = 0.0, None
        while t < 20 and moved is None:
            xo, vo = (-30.0, 10.0) if t < 1.0 else (-15.0, 0.0)
            cmd = d.act(view(t=t, x=-8.0, v=0.0, xo=xo, vo=vo))
            if cmd.kind is CommandKind.FORWARD and cmd.speed > 0:
                moved = t
            t = round(t + 0.1, 9)
        starts[mood] = moved
    happy_hes, sad_hes = 2.0 * (1 - P.mood_hesitation_effect), 2.0 * (1 + P.mood_hesitation_effect)
    assert starts[Mood.HAPPY] is not None and starts[Mood.SAD] is not None
    assert starts[Mood.HAPPY] >= 1.0 + 0.5 + 0.8 * happy_hes
    assert starts[Mood.SAD] >= 1.0 + 0.5 + 0.8 * sad_hes
    assert starts[Mood.SAD] > starts[Mood.HAPPY] + 1.0


def test_holds_a_changed_decision_for_its_reaction_delay():
    d = person(reaction_delay=0.8)
    d.reset(mood=Mood.HAPPY, rng=np.random.default_rng(0))
    assert d.act(view(t=0.0, x=-8.0, v=0.0, xo=-30.0, vo=12.0)) is BRAKE
    kinds = [d.act(view(t=0.1 * k, x=-8.0, v=0.0, xo=-10.0, vo=0.0)).kind for k in range(1, 30)]
    first_go = kinds.index(CommandKind.FORWARD)
    assert first_go + 1 >= 8, "it reacted before its reaction delay"


@pytest.mark.parametrize(("start", "end"), [(-5.0, -7.0), (-2.0, -5.0)])
def test_backs_up_when_stopped_in_the_avs_path_while_it_comes(start, end):
    # stopped past its stop line (-7 m): back to the line, but at most backup_distance (3 m)
    d = person(reaction_delay=0.5)
    d.reset(mood=Mood.SAD, rng=np.random.default_rng(0))
    x, t, reversed_for, v = start, 0.0, 0.0, 0.0
    cmds = []
    while t < 9.0:
        xo = -40.0 + 8.0 * t  # the AV comes at 8 m/s
        cmd = d.act(view(t=t, x=x, v=v, xo=xo, vo=8.0, crossed=xo >= 6.1))
        cmds.append(cmd.kind)
        v = 0.0
        if cmd.kind is CommandKind.REVERSE:
            assert 0 < cmd.speed <= 2.0
            x -= cmd.speed * 0.1
            v = -cmd.speed
            reversed_for += cmd.speed * 0.1
        t = round(t + 0.1, 9)
    assert CommandKind.REVERSE in cmds
    assert cmds[:5] == [CommandKind.BRAKE] * 5, "not before noticing (reaction delay)"
    assert x == pytest.approx(end, abs=0.11) and reversed_for <= P.backup_distance + 0.11
    last_reverse = len(cmds) - 1 - cmds[::-1].index(CommandKind.REVERSE)
    assert CommandKind.BRAKE in cmds[last_reverse:], "then it waits for the AV"
    assert cmds[-1] is CommandKind.FORWARD, "and goes once the AV has crossed"


def test_no_deadlock_it_goes_after_waiting_long_enough():
    # an AV that hovers 10 m out "moving" at 5 m/s for ever would keep a cautious driver waiting
    d = person(sensitivity=1.0)
    d.reset(mood=Mood.SAD, rng=np.random.default_rng(0))
    t, went = 0.0, None
    while t < 60 and went is None:
        cmd = d.act(view(t=t, x=-8.0, v=0.0, xo=-10.0, vo=5.0))
        if cmd.kind is CommandKind.FORWARD:
            went = t
        t = round(t + 0.1, 9)
    assert went is not None and P.max_wait <= went <= P.max_wait + 3.0


def test_free_road_completes_the_route_and_sad_is_slower():
    c = Crossing(av_start=-400.0)  # the AV is far away: nothing to yield to
    d = person()
    times = {
        m: run_trial(d, m, np.random.default_rng(3), ScriptedAV("B"), c).human_time for m in Mood
    }
    assert times[Mood.SAD] > times[Mood.HAPPY] + 1.5


# -- the parts of a step, one at a time (MoodDriver.act calls them in this order) -----------

def started(**changes) -> MoodDriver:
    d = person(**changes)
    d.reset(mood=Mood.HAPPY, rng=np.random.default_rng(0))
    d.see_speed_limit(LIMIT)
    return d


def test_wish_goes_behind_a_crossed_stopped_or_far_av_and_never_into_one_in_its_path():
    d = started(sensitivity=0.0)
    assert d.wish(view(x=-20.0, v=8.0, xo=10.0, vo=14.0, crossed=True)) == Wish(True, False,
                                                                                 False)
    # the AV's front 1 m before the conflict point is within the 2 m path margin
    assert d.wish(view(x=-20.0, v=8.0, xo=-1.0, vo=5.0)) == Wish(False, True, True)
    assert d.wish(view(x=-20.0, v=8.0, xo=-15.0, vo=0.0)) == Wish(True, False, True)
    assert d.wish(view(x=-20.0, v=8.0, xo=-300.0, vo=14.0)) == Wish(True, False, False)
    # 23 m at a perceived 9.1 m/s is 2.5 s; the driver needs 2.4 s to clear, plus its gap
    assert d.wish(view(x=-20.0, v=8.0, xo=-25.0, vo=14.0)) == Wish(False, False, True)


def test_wish_goes_when_the_av_brakes_to_a_stop_before_its_path():
    d = started(sensitivity=0.0)
    assert not d.wish(view(t=0.0, x=-20.0, v=8.0, xo=-30.0, vo=14.0)).go
    assert not d.wish(view(t=0.1, x=-19.2, v=8.0, xo=-28.6, vo=13.9)).go  # 1 m/s^2: no cue
    assert d.wish(view(t=0.2, x=-18.4, v=8.0, xo=-27.2, vo=13.4)).go  # 5 m/s^2: stops in time


def test_wish_of_a_committed_driver_goes_on_unless_the_av_looms():
    fresh, committed = started(sensitivity=0.0), started(sensitivity=0.0)
    # 10 m before the conflict point at 12 m/s it cannot stop comfortably before its line
    committed.drive(view(x=-10.0, v=12.0, xo=-60.0, vo=10.0), True, False, False)
    coming = view(x=-10.0, v=5.0, xo=-30.0, vo=10.0)
    assert not fresh.wish(coming).go and committed.wish(coming).go
    assert not committed.wish(view(t=0.1, x=-10.0, v=5.0, xo=-10.0, vo=10.0)).go  # it looms


def test_standstill_counts_the_wait_after_which_the_driver_goes_anyway():
    d = started()
    hovering = {"x": -8.0, "v": 0.0, "xo": -10.0, "vo": 5.0}  # an AV that never arrives
    assert d.note_standstill(view(t=0.0, **hovering))
    assert not d.note_standstill(view(t=5.0, x=-8.0, v=1.0, xo=-10.0, vo=5.0))
    assert d.note_standstill(view(t=6.0, **{**hovering, "v": -0.2}))  # barely reversing
    assert not d.wish(view(t=15.9, **hovering)).go, "the wait starts again at t = 6 s"
    assert d.wish(view(t=16.0, **hovering)) == Wish(True, False, True)
    assert not d.wish(view(t=30.0, x=-8.0, v=0.0, xo=-1.0, vo=0.5)).go, "not into the AV"


def test_decide_takes_the_first_wish_at_once_and_a_changed_one_after_the_reaction_delay():
    d = started(reaction_delay=0.7)
    stay, go = Wish(False, False, False), Wish(True, False, False)
    assert d.decide(0.0, stay, False) is False
    assert [d.decide(round(0.1 * k, 9), go, False) for k in range(1, 9)] == [False] * 7 + [True]
    d = started(reaction_delay=0.7)
    d.decide(0.0, stay, False)
    d.decide(0.1, go, False)
    d.decide(0.3, stay, False)  # changed its mind back: the delay starts again at t = 0.5
    assert not d.decide(0.5, go, False) and not d.decide(1.1, go, False)
    assert d.decide(1.2, go, False)


def test_decide_adds_the_hesitation_to_start_off_with_the_av_near():
    d = started(reaction_delay=0.5, hesitation=2.0)
    d.note_standstill(view(t=0.0, x=-8.0))
    d.decide(0.0, Wish(False, False, True), True)
    near = Wish(True, False, True)
    went = next(t for t in (round(0.1 * k, 9) for k in range(1, 100)) if d.decide(t, near, True))
    assert went == pytest.approx(0.1 + 0.5 + d.trial.hesitation, abs=0.1 + 1e-9)
    far = started(reaction_delay=0.5, hesitation=2.0)
    far.decide(0.0, Wish(False, False, False), True)
    assert not far.decide(0.1, Wish(True, False, False), True)
    assert not far.decide(0.5, Wish(True, False, False), True)
    assert far.decide(0.6, Wish(True, False, False), True), "the AV far: no hesitation"


def test_drive_ramps_up_to_go_and_slows_to_stand_before_the_line_to_yield():
    d = started(accel=2.3)
    cmd = d.drive(view(x=-50.0, v=5.0), True, False, False)
    assert cmd.kind is CommandKind.FORWARD and cmd.speed == pytest.approx(5.23)
    assert d.drive(view(x=-20.0, v=8.0, xo=-2.0), False, False, True) is BRAKE  # AV in path
    # 12 m of room to stop 1 m before the line (-7 m) at 3 m/s^2: at most 8.49 m/s
    cmd = d.drive(view(x=-20.0, v=9.0), False, False, False)
    assert cmd.kind is CommandKind.FORWARD and cmd.speed == pytest.approx(72**0.5)
    assert d.drive(view(x=-8.01, v=0.5), False, False, False) is BRAKE  # as good as there
    assert d.drive(view(x=-7.9, v=0.5), False, False, False) is BRAKE  # past where it stands


def test_drive_goes_through_once_it_cannot_stop_before_the_avs_path():
    d = started(reaction_delay=0.7)
    assert d.decide(0.0, Wish(False, False, True), False) is False
    cmd = d.drive(view(x=-5.0, v=10.0), False, False, False)  # 3 m to the path at 10 m/s
    assert cmd.kind is CommandKind.FORWARD and cmd.speed > 10.0
    assert d.decide(0.1, Wish(False, False, True), False), "now it goes, at once"


def test_drive_backs_up_to_its_line_once_after_stopping_past_it():
    d = started(reaction_delay=0.5)
    stopped_past = {"x": -5.0, "v": 0.0, "xo": -40.0, "vo": 8.0}
    d.note_standstill(view(t=0.0, **stopped_past))
    assert d.drive(view(t=0.4, **stopped_past), False, True, False) is BRAKE, "not noticed yet"
    assert d.drive(view(t=0.5, **stopped_past), False, True, False).kind is CommandKind.REVERSE
    assert d.drive(view(t=0.6, x=-6.0, v=-1.0, xo=-35.0, vo=8.0), False, False,
                   False).kind is CommandKind.REVERSE
    # at its line: it stops backing, and not again
    assert d.drive(view(t=2.0, x=-7.0, v=0.0, xo=-25.0, vo=8.0), False, True, False) is BRAKE
    assert d.drive(view(t=3.0, x=-7.0, v=0.0, xo=-20.0, vo=8.0), False, True, False) is BRAKE
