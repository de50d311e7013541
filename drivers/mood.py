"""The mood-conditioned driver: the default simulated participant.

Every step the driver asks one question, "may I go before the AV?", and acts on a changed
answer only after its reaction delay (plus its hesitation when it is standing still with the
AV near). It goes when the AV has crossed, is stopped, is braking to a stop before its path,
or is far enough away: the AV's time to reach the driver's path, judged as its distance over
its perceived speed (fast AVs are underestimated), must exceed the driver's own time to
clear the conflict zone by the accepted gap. Otherwise it yields: it keeps its speed while
it can still stop comfortably and brakes to stand just before its stop line. Once it can no
longer stop comfortably it is committed and drives through, unless the AV looms, a collision
is certain and a hard stop before the AV's path is still possible. Stopped past its stop
line while the AV comes, it backs up a little. Having waited `max_wait` seconds it goes
anyway (unless the AV stands in its path). docs/drivers.md has the full description.

Its cruise speed is a share of the speed limit of the lane it is on, so the same participant
drives plausibly on a 30 km/h and a 70 km/h road.
The music shifts the traits (`drivers.traits`): under sad music the driver cruises slower,
waits for a larger gap and hesitates longer; under happy music the reverse.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from drivers.base import BRAKE, CommandKind, DriverCommand, DriverView, Mood
from drivers.params import parse_params
from drivers.traits import (
    MIN_CRUISE,
    V1_DEFAULTS,
    MoodParams,
    Traits,
    TrialTraits,
    draw_traits,
    trial_traits,
)

_FORWARD = CommandKind.FORWARD


class Wish(NamedTuple):
    """What the driver would like to do at one step (part 1 of `MoodDriver.act`)."""

    go: bool
    """Go before the AV (else yield)."""
    av_in_path: bool
    """The AV's front is in the driver's path: it cannot go, however long it has waited."""
    av_near: bool
    """The AV is within `near_distance` of the conflict point: starting off hesitates."""


# the eight wishes made once: `act` runs every step and allocates nothing but its command
_WISHES = tuple(Wish(bool(k & 4), bool(k & 2), bool(k & 1)) for k in range(8))


class MoodDriver:
    """One simulated participant whose driving the background music shifts.

    `mood_effect=False` gives the control driver: identical traits and random draws, but
    the music changes nothing.
    """

    __slots__ = (
        "params",
        "traits",
        "mood_effect",
        "trial",
        "mood",
        "_share",
        "_limit",
        "_cruise",
        "_accel",
        "_gap",
        "_hes",
        "_delay",
        "_cruise_cmd",
        "_reverse_cmd",
        "_go",
        "_pending",
        "_pending_since",
        "_committed",
        "_stopped_since",
        "_backing",
        "_backup_from",
        "_backed_up",
        "_prev_other_speed",
    )

    def __init__(self, traits: Traits, params: MoodParams, *, mood_effect: bool = True) -> None:
        self.params = params
        self.traits = traits
        self.mood_effect = mood_effect
        self._accel = traits.accel
        self._delay = traits.reaction_delay
        self._reverse_cmd = DriverCommand.reverse(params.backup_speed)
        self.reset(mood=Mood.HAPPY, rng=np.random.default_rng(0))

    def reset(self, *, mood: Mood, rng: np.random.Generator) -> None:
        """Start a trial: apply the music's shift and draw this trial's noise."""
        self.mood = Mood.parse(mood)
        self.trial: TrialTraits = trial_traits(
            self.traits, self.params, self.mood, rng, mood_effect=self.mood_effect
        )
        self._share = self.trial.cruise_share
        self._limit = -1.0  # the lane limit the cruise speed was last set for
        self._cruise = 0.0
        self._gap = self.trial.accepted_gap
        self._hes = self.trial.hesitation
        self._go: bool | None = None  # the decision acted on; None before the first step
        self._pending = False
        self._pending_since = 0.0
        self._committed = False
        self._stopped_since = -1.0
        self._backing = False
        self._backup_from = 0.0
        self._backed_up = False
        self._prev_other_speed = -1.0

    # ---------------------------------------------------------------- the step
    def act(self, view: DriverView) -> DriverCommand:
        if view.speed_limit != self._limit:
            self.see_speed_limit(view.speed_limit)
        if view.own_distance >= view.clear_distance:  # through the conflict zone: just drive
            return self._ramp(view.own_speed, view.dt, self._cruise)
        stopped = self.note_standstill(view)
        wish = self.wish(view)
        go = self.decide(view.time, wish, stopped)
        return self.drive(view, go, stopped, wish.av_in_path)

    # The parts of a step, in the order `act` calls them; each reads and updates the driver's
    # own state, so a test can drive one part on its own (after `see_speed_limit`).
    def see_speed_limit(self, limit: float) -> None:
        """Set the cruise speed for a lane with this speed limit (m/s)."""
        # a person's speed is relative to the road's: the same share on every lane
        self._limit = limit
        self._cruise = max(MIN_CRUISE, self._share * limit)
        self._cruise_cmd = DriverCommand(_FORWARD, self._cruise)

    def note_standstill(self, view: DriverView) -> bool:
        """Whether the car stands still; remembers since when (the waits count from then)."""
        v = view.own_speed
        stopped = (v if v > 0.0 else -v) < self.params.stopped_speed
        if stopped:
            if self._stopped_since < 0.0:
                self._stopped_since = view.time
        else:
            self._stopped_since = -1.0
        return stopped

    def wish(self, view: DriverView) -> Wish:
        """1. What the driver would like to do now: go before the AV, or yield."""
        p = self.params
        x = view.own_distance
        v = view.own_speed
        vo = view.other_speed
        prev = self._prev_other_speed
        self._prev_other_speed = vo
        margin = p.path_margin
        av_in_path = False
        near = False
        if view.other_crossed or view.other_finished:
            want = True
        else:
            xo = view.other_distance
            near = -xo < p.near_distance
            d_o = -xo - margin  # AV's front to my path
            if d_o <= 0.0:  # the AV is in my path
                want = False
                av_in_path = True
            elif vo <= p.stopped_speed:
                want = True
            else:
                decel_o = (prev - vo) / view.dt if prev >= 0.0 else 0.0
                if decel_o > p.brake_cue and vo * vo < 2.0 * decel_o * d_o:
                    want = True  # braking to a stop before my path
                else:
                    t_me = self._time_to(view.clear_distance - x, v)
                    if self._committed:
                        # keep going unless the AV looms (judged exactly then), a crash is
                        # certain, and a hard stop before the AV's path still works
                        want = not (
                            d_o < vo * p.alarm_time
                            and d_o < vo * t_me
                            and v * v < 2.0 * p.hard_decel * (-x - margin)
                        )
                    else:
                        ref = p.speed_reference
                        seen = vo if vo <= ref else ref + p.speed_judgement * (vo - ref)
                        want = d_o / seen - t_me >= self._gap
        if (
            not want
            and not av_in_path
            and self._stopped_since >= 0.0
            and view.time - self._stopped_since >= p.max_wait
        ):
            want = True  # waited long enough: go, unless the AV stands in the way
        return _WISHES[4 * want + 2 * av_in_path + near]

    def decide(self, t: float, wish: Wish, stopped: bool) -> bool:
        """2. The decision acted on: a changed wish only after the reaction delay (plus the
        hesitation when it means starting off with the AV near)."""
        want = wish.go
        go = self._go
        if go is None:
            go = self._go = want
            self._pending = want
        elif want != go:
            if want != self._pending:
                self._pending = want
                self._pending_since = t
            hold = self._delay
            since = self._pending_since
            if want and stopped and wish.av_near:
                hold += self._hes
                if self._stopped_since > since:
                    since = self._stopped_since
            if t - since >= hold - 1e-9:
                go = self._go = want
                if not go:
                    self._committed = False
        else:
            self._pending = want
        return go

    def drive(self, view: DriverView, go: bool, stopped: bool, av_in_path: bool
              ) -> DriverCommand:
        """3. The command for the decision: finish backing up, go (committing once it can no
        longer stop comfortably), or yield."""
        p = self.params
        x = view.own_distance
        v = view.own_speed
        stopline = view.stopline_distance
        if self._backing:
            if go or x <= stopline or self._backup_from - x >= p.backup_distance:
                self._backing = False
                self._backed_up = True
            else:
                return self._reverse_cmd
        if go:
            if not self._committed:
                room = stopline - p.stop_standoff - x
                if x > stopline or v * v >= 2.0 * p.comfort_decel * room:
                    self._committed = True
            return self._ramp(v, view.dt, self._cruise)
        return self._yield(view, stopped, av_in_path)

    # ---------------------------------------------------------------- helpers
    def _yield(self, view: DriverView, stopped: bool, av_in_path: bool) -> DriverCommand:
        """Brake to stand just before the stop line; drive through if that is no longer
        possible; back up if stopped past the line while the AV comes."""
        if av_in_path:
            return BRAKE
        p = self.params
        x = view.own_distance
        v = view.own_speed
        stopline = view.stopline_distance
        if not stopped and v * v > 2.0 * p.hard_decel * (-x - p.path_margin):
            # cannot stop before the AV's path any more: drive through
            self._go = self._pending = self._committed = True
            return self._ramp(v, view.dt, self._cruise)
        if (
            stopped
            and not self._backed_up
            and x > stopline + 0.5
            and not (view.other_crossed or view.other_finished)
            and view.other_speed > p.stopped_speed
            and view.time - self._stopped_since >= self._delay
        ):
            self._backing = True
            self._backup_from = x
            return self._reverse_cmd
        room = stopline - p.stop_standoff - x
        if room <= 0.0:
            return BRAKE
        target = math.sqrt(2.0 * p.comfort_decel * room)
        if target < p.stopped_speed:
            return BRAKE
        return self._ramp(v, view.dt, target if target < self._cruise else self._cruise)

    def _ramp(self, v: float, dt: float, target: float) -> DriverCommand:
        """Raise the speed towards `target` at the driver's own acceleration."""
        s = (v if v > 0.0 else 0.0) + self._accel * dt
        if s >= target:
            return self._cruise_cmd if target == self._cruise else DriverCommand(_FORWARD, target)
        return DriverCommand(_FORWARD, s)

    def _time_to(self, dist: float, v: float) -> float:
        """Own time to drive `dist` metres, accelerating from `v` to the cruise speed."""
        if dist <= 0.0:
            return 0.0
        a = self._accel
        vc = self._cruise
        if v < 0.0:
            v = 0.0
        if v >= vc:
            return dist / v
        s_ramp = (vc * vc - v * v) / (2.0 * a)
        if dist <= s_ramp:
            return (math.sqrt(v * v + 2.0 * a * dist) - v) / a
        return (vc - v) / a + (dist - s_ramp) / vc


def make_mood_driver(params: Mapping[str, Any], rng: np.random.Generator) -> MoodDriver:
    """Mood-conditioned driver (default): sad music -> slower, more cautious; happy -> bolder.

    Draws one participant's traits from the population in `MoodParams` using `rng`.
    """
    p = parse_params(MoodParams, params, driver="mood")
    return MoodDriver(draw_traits(p, rng), p, mood_effect=True)


def make_mood_v1_driver(params: Mapping[str, Any], rng: np.random.Generator) -> MoodDriver:
    """The mood driver with its pre-calibration (v1) defaults, so that earlier runs reproduce.

    Those defaults were chosen by looking at the study's outcome; use `mood` for new studies.
    """
    p = parse_params(MoodParams, {**V1_DEFAULTS, **dict(params or {})}, driver="mood-v1")
    return MoodDriver(draw_traits(p, rng), p, mood_effect=True)
