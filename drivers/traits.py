"""The mood driver's parameters, a participant's traits, and how music shifts them.

Three layers, each drawn from its own generator so that nothing else can leak into them:

1. `MoodParams` (user-settable): the population distribution of participants, the size of
   the mood effect, per-trial noise, and a few shared driving constants.
2. `Traits` (per participant, drawn once from the participant's rng by `draw_traits`): the
   person's neutral-mood cruise speed, acceleration, accepted gap, hesitation, reaction
   delay and mood sensitivity.
3. `TrialTraits` (per trial, from the trial rng by `trial_traits`): the traits after the
   music's shift and a little trial-to-trial noise. Exactly three standard normals are
   drawn per trial whatever the mood, so the mood cannot leak through the random stream.

Mood shift for a participant with sensitivity s (0..1) under the dial m = `music_effect`:
k = +m*s under happy music, -m*s under sad music, k = 0 with the effect switched off (the
`mood-blind` control, which m = 0 equals exactly):

    cruise     = cruise_share * (1 + mood_speed_effect * k)
    gap        = accepted_gap * (1 - mood_gap_effect * k)
    hesitation = hesitation   * (1 - mood_hesitation_effect * k)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drivers.base import Mood
from drivers.params import param

MAX_CRUISE_SHARE = 0.96
"""Upper bound of a cruise speed as a share of the lane's limit (16 m/s, the human vType's max
speed, on the shipped crossing's 16.67 m/s lanes)."""
MIN_CRUISE = 0.5
"""Lower bound of a cruise speed, m/s."""


@dataclass(frozen=True, slots=True)
class MoodParams:
    """Parameters of the `mood` and `mood-blind` drivers (see docs/drivers.md for the table)."""

    # -- the population of participants (between-person spread) --
    cruise_share_mean: float = param(
        0.842,
        unit="x limit",
        low=0.1,
        high=0.96,
        doc="mean neutral-mood cruise speed, as a share of the lane's speed limit",
    )
    cruise_share_sd: float = param(
        0.072, unit="x limit", low=0, high=0.3, doc="between-participant sd of the cruise share"
    )
    accel_mean: float = param(
        3.6746, unit="m/s^2", low=0.3, high=6, doc="mean rate at which a driver raises its speed"
    )
    accel_sd: float = param(0.3, unit="m/s^2", low=0, high=3, doc="sd of the acceleration")
    gap_mean: float = param(
        2.0,
        unit="s",
        low=0,
        high=10,
        doc="mean neutral accepted time gap: AV arrival minus own clearing time needed to go first",
    )
    gap_sd: float = param(0.5, unit="s", low=0, high=5, doc="sd of the accepted gap")
    hesitation_mean: float = param(
        1.1985,
        unit="s",
        low=0,
        high=10,
        doc="mean neutral hesitation before moving off from a stop while the AV is near",
    )
    hesitation_sd: float = param(0.5, unit="s", low=0, high=5, doc="sd of the hesitation")
    reaction_delay_mean: float = param(
        1.2,
        unit="s",
        low=0,
        high=3,
        doc="mean delay before a changed go/yield decision is acted on",
    )
    reaction_delay_sd: float = param(0.15, unit="s", low=0, high=1, doc="sd of the delay")
    sensitivity_mean: float = param(
        0.7, unit="1", low=0, high=1, doc="mean mood sensitivity (0: music has no effect)"
    )
    sensitivity_concentration: float = param(
        4.0,
        unit="1",
        low=0.5,
        high=1000,
        doc="Beta concentration of the sensitivity (small: more spread, more unaffected people)",
    )
    # -- the music's effect: one dial over all shifts, then each shift's size --
    music_effect: float = param(
        1.0,
        unit="1",
        low=0,
        high=3,
        doc="scales every music shift below: 0 is the mood-blind control exactly, 1 the "
        "declared default (docs/drivers.md), 2 twice the shifts",
    )
    # -- the mood effect at music_effect = 1, for a fully sensitive participant (s = 1) --
    mood_speed_effect: float = param(
        0.16,
        unit="1",
        low=0,
        high=0.9,
        doc="relative cruise-speed change: happy x(1+e), sad x(1-e)",
    )
    mood_gap_effect: float = param(
        0.6, unit="1", low=0, high=0.9, doc="relative accepted-gap change: sad x(1+e), happy x(1-e)"
    )
    mood_hesitation_effect: float = param(
        0.5, unit="1", low=0, high=0.9, doc="relative hesitation change: sad x(1+e), happy x(1-e)"
    )
    # -- trial-to-trial noise (coefficients of variation) --
    trial_speed_cv: float = param(0.05, unit="1", low=0, high=0.3, doc="cruise-speed noise")
    trial_gap_cv: float = param(0.15, unit="1", low=0, high=1, doc="accepted-gap noise")
    trial_hesitation_cv: float = param(0.25, unit="1", low=0, high=1, doc="hesitation noise")
    # -- perception --
    speed_judgement: float = param(
        0.3,
        unit="1",
        low=0,
        high=1,
        doc="share of the AV's speed above speed_reference that the driver perceives (1: exact)",
    )
    speed_reference: float = param(
        7.0,
        unit="m/s",
        low=0,
        high=30,
        doc="AV speeds up to this are judged exactly; faster ones are underestimated",
    )
    brake_cue: float = param(
        1.5,
        unit="m/s^2",
        low=0,
        high=20,
        doc="AV deceleration above which the driver reads it as braking for it",
    )
    alarm_time: float = param(
        1.5,
        unit="s",
        low=0,
        high=10,
        doc="AV time to the driver's path below which it is judged exactly (it looms)",
    )
    # -- driving constants shared by all participants --
    comfort_decel: float = param(
        3.0, unit="m/s^2", low=0.5, high=10, doc="deceleration of a planned stop at the stop line"
    )
    hard_decel: float = param(
        6.0,
        unit="m/s^2",
        low=1,
        high=12,
        doc="hardest braking the driver counts on (the vType decel)",
    )
    stop_standoff: float = param(
        1.0, unit="m", low=0, high=10, doc="where a yielding driver aims to stop, before the line"
    )
    path_margin: float = param(
        2.0,
        unit="m",
        low=0,
        high=20,
        doc="distance before the conflict point at which a front bumper enters the other's path",
    )
    near_distance: float = param(
        40.0,
        unit="m",
        low=0,
        high=500,
        doc="AV distance to the conflict point within which it counts as near (hesitation)",
    )
    stopped_speed: float = param(
        0.3, unit="m/s", low=0.01, high=3, doc="speed below which a car counts as stopped"
    )
    backup_speed: float = param(
        1.0, unit="m/s", low=0.1, high=5, doc="reversing speed when stopped in the AV's path"
    )
    backup_distance: float = param(
        3.0, unit="m", low=0, high=20, doc="longest back-up in one trial"
    )
    max_wait: float = param(
        10.0,
        unit="s",
        low=0.5,
        high=600,
        doc="after waiting this long at a stop the driver goes (no deadlock)",
    )


@dataclass(frozen=True, slots=True)
class Traits:
    """One participant's neutral-mood traits (SI units)."""

    cruise_share: float
    """Preferred cruise speed as a share of the lane's speed limit."""
    accel: float
    """Rate at which the driver raises its speed target, m/s^2."""
    accepted_gap: float
    """Time margin (AV arrival minus own clearing time, s) needed to go before the AV."""
    hesitation: float
    """Wait after stopping before moving off while the AV is near, s."""
    reaction_delay: float
    """Delay before a changed go/yield decision is acted on, s."""
    sensitivity: float
    """How strongly music moves this person, 0..1."""


@dataclass(frozen=True, slots=True)
class TrialTraits:
    """The traits in force for one trial: shifted by the music, with trial noise."""

    cruise_share: float  # of the lane's speed limit
    accepted_gap: float
    hesitation: float


def _lognormal(rng: np.random.Generator, mean: float, sd: float) -> float:
    """A positive draw with the given mean and sd (one standard normal consumed)."""
    z = float(rng.standard_normal())
    if mean <= 0.0:
        return 0.0
    sigma2 = math.log1p((sd / mean) ** 2)
    return mean * math.exp(math.sqrt(sigma2) * z - 0.5 * sigma2)


def draw_traits(params: MoodParams, rng: np.random.Generator) -> Traits:
    """Draw one participant from the population (a fixed number of draws, in a fixed order)."""
    p = params
    cruise = p.cruise_share_mean + p.cruise_share_sd * float(rng.standard_normal())
    cruise = min(MAX_CRUISE_SHARE, max(0.5 * p.cruise_share_mean, cruise))
    accel = _lognormal(rng, p.accel_mean, p.accel_sd)
    gap = _lognormal(rng, p.gap_mean, p.gap_sd)
    hesitation = _lognormal(rng, p.hesitation_mean, p.hesitation_sd)
    reaction = _lognormal(rng, p.reaction_delay_mean, p.reaction_delay_sd)
    m, c = p.sensitivity_mean, p.sensitivity_concentration
    sensitivity = m if m <= 0.0 or m >= 1.0 else float(rng.beta(m * c, (1.0 - m) * c))
    return Traits(cruise, max(0.1, accel), gap, hesitation, reaction, sensitivity)


def mood_sign(mood: Mood) -> float:
    """+1 for happy music, -1 for sad music."""
    return 1.0 if mood is Mood.HAPPY else -1.0


def shift(
    traits: Traits,
    params: MoodParams,
    mood: Mood,
    *,
    mood_effect: bool = True,
    z: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> TrialTraits:
    """The traits in force under `mood`; `z` are the trial's three standard normals."""
    p = params
    k = mood_sign(mood) * traits.sensitivity * p.music_effect if mood_effect else 0.0
    zs, zg, zh = (max(-3.0, min(3.0, v)) for v in z)
    # a dial above 1 may not turn a time or a speed negative: each factor stays >= 0.05
    cruise = (
        traits.cruise_share
        * max(0.05, 1.0 + p.mood_speed_effect * k)
        * (1.0 + p.trial_speed_cv * zs)
    )
    gap = (
        traits.accepted_gap
        * max(0.05, 1.0 - p.mood_gap_effect * k)
        * _lognormal_factor(p.trial_gap_cv, zg)
    )
    hes = (
        traits.hesitation
        * max(0.05, 1.0 - p.mood_hesitation_effect * k)
        * _lognormal_factor(p.trial_hesitation_cv, zh)
    )
    return TrialTraits(min(MAX_CRUISE_SHARE, cruise), gap, hes)


def trial_traits(
    traits: Traits,
    params: MoodParams,
    mood: Mood,
    rng: np.random.Generator,
    *,
    mood_effect: bool = True,
) -> TrialTraits:
    """Draw one trial's noise (always three standard normals) and apply the mood shift."""
    z = rng.standard_normal(3)
    return shift(
        traits, params, mood, mood_effect=mood_effect, z=(float(z[0]), float(z[1]), float(z[2]))
    )


def _lognormal_factor(cv: float, z: float) -> float:
    """A mean-one positive noise factor with coefficient of variation `cv`."""
    if cv <= 0.0:
        return 1.0
    sigma2 = math.log1p(cv * cv)
    return math.exp(math.sqrt(sigma2) * z - 0.5 * sigma2)


V1_DEFAULTS: dict[str, float] = {
    "cruise_share_mean": 0.72,
    "accel_mean": 2.3,
    "hesitation_mean": 1.2,
    "reaction_delay_mean": 0.7,
    "cruise_share_sd": 0.048,
    "gap_mean": 1.5,
    "sensitivity_mean": 0.9,
    "sensitivity_concentration": 1.5,
    "mood_speed_effect": 0.3,
    "mood_gap_effect": 0.9,
}
"""The `mood` driver's defaults up to moodcross 0.1 (driver `mood-v1`): chosen by looking at
the study's outcome, kept only so that earlier runs reproduce (docs/drivers.md)."""
