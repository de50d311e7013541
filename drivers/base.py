"""The human-driver contract: what a simulated person perceives, what they can do, and the
protocol a driver model implements.

A driver never touches SUMO. Every simulation step the world hands it a frozen `DriverView`
and applies the `DriverCommand` it returns, within the vehicle type's accel/decel limits.
This module imports nothing from the rest of the project, so a third-party driver package
depends only on `drivers.base`.

Sign convention for distances: a car's *signed distance to the conflict point* is negative
while it approaches the point where the two routes cross, zero on it, positive after it.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np


class DriverError(ValueError):
    """A user mistake about drivers: unknown name, bad parameter, unreadable replay file (a
    `ValueError`: an env's bad argument is caught by `except ValueError`)."""


class NonFiniteCommand(DriverError):
    """A driver's command was not a `DriverCommand` with a finite speed."""


class Mood(str, enum.Enum):  # noqa: UP042 (StrEnum needs Python 3.11)
    """The background music's mood pool (the paper's happy / sad song pools)."""

    HAPPY = "happy"
    SAD = "sad"

    @classmethod
    def parse(cls, value: str | Mood) -> Mood:
        try:
            return cls(value)
        except ValueError:
            raise DriverError(f"unknown mood {value!r}; expected 'happy' or 'sad'") from None


@dataclass(frozen=True, slots=True)
class DriverView:
    """What the person in the human car perceives at one simulation step (SI units)."""

    time: float
    """Seconds since the trial started."""
    dt: float
    """Simulation step length, s."""
    own_distance: float
    """Own front bumper's signed distance to the conflict point along the own route, m."""
    own_speed: float
    """Own signed speed, m/s (negative while reversing)."""
    other_distance: float
    """The AV's front bumper's signed distance to the conflict point along its route, m."""
    other_speed: float
    """The AV's speed, m/s."""
    route_length: float
    """Own route length, m; the trial ends for this car when it has driven it all."""
    route_position: float
    """Own front bumper's position along the own route, m (0 is the start of the route's
    first lane; a car starts with its front bumper one car length in)."""
    stopline_distance: float
    """Own stop line's signed distance to the conflict point, m (negative: before it)."""
    clear_distance: float
    """Signed distance past the conflict point at which a car has cleared the other's path, m."""
    other_crossed: bool
    """True once the AV has cleared the conflict point (or finished its route)."""
    other_finished: bool
    """True once the AV has reached the end of its route."""
    speed_limit: float
    """Speed limit of the lane the car is on, m/s (what the road signs say)."""


class CommandKind(enum.Enum):
    FORWARD = "forward"
    """Drive forward towards `speed` (m/s)."""
    BRAKE = "brake"
    """Brake to a standstill at the vehicle's decel and stay there."""
    REVERSE = "reverse"
    """Back up at `speed` (m/s, positive)."""
    SUMO = "sumo"
    """Let SUMO's own car-following and right-of-way model drive this step."""


@dataclass(frozen=True, slots=True)
class DriverCommand:
    """One step's control input: the paper's three controls (speed forward, reverse, brake),
    plus handing the wheel to SUMO for the `sumo` baseline driver."""

    kind: CommandKind
    speed: float = 0.0

    def __post_init__(self) -> None:
        # NaN would silently become 0 or SUMO's full speed, inf a car teleported to -inf
        try:
            finite = math.isfinite(self.speed)
        except TypeError:
            finite = False
        if not finite or not isinstance(self.kind, CommandKind):
            check_command(self)

    @classmethod
    def forward(cls, speed: float) -> DriverCommand:
        speed = float(speed)
        return cls(CommandKind.FORWARD, 0.0 if speed < 0.0 else speed)  # NaN stays NaN

    @classmethod
    def reverse(cls, speed: float) -> DriverCommand:
        return cls(CommandKind.REVERSE, abs(float(speed)))


def check_command(command: object) -> None:
    """Raise `NonFiniteCommand` unless `command` is a DriverCommand with a finite speed."""
    kind = getattr(command, "kind", None)
    if not isinstance(command, DriverCommand) or not isinstance(kind, CommandKind):
        raise NonFiniteCommand(f"returned {command!r}, not a DriverCommand")
    try:
        if math.isfinite(command.speed):
            return
    except TypeError:
        pass
    raise NonFiniteCommand(f"returned a {kind.value} command with speed {command.speed!r}; "
                           "speeds must be finite numbers (m/s)")


BRAKE = DriverCommand(CommandKind.BRAKE)
SUMO_DRIVES = DriverCommand(CommandKind.SUMO)


@runtime_checkable
class Driver(Protocol):
    """A simulated person. One instance per participant; `reset` starts every trial."""

    def reset(self, *, mood: Mood, rng: np.random.Generator) -> None:
        """Start a trial under `mood`; per-trial randomness comes from `rng` only."""
        ...

    def act(self, view: DriverView) -> DriverCommand:
        """Return this step's command."""
        ...


class DriverFactory(Protocol):
    """What an entry point in the `moodcross.drivers` group points at.

    Called once per participant with the user's parameters (already a plain mapping; the
    factory validates them against its own parameter set and raises `DriverError` naming a
    bad one) and the participant's generator (for drawing the participant's traits).
    The first line of the factory's docstring is its one-line description.
    """

    def __call__(self, params: Mapping[str, Any], rng: np.random.Generator) -> Driver: ...
