"""A person at the wheel: the `human` driver turns the paper's three controls (speed forward,
reverse, brake) into driver commands, reading the current control from an *input source*.

The source is a live keyboard or gamepad, handed over as a value: `LiveHuman(source)` is the
driver factory to pass as an env's `driver` (`moodcross play` passes its window's), or a
scripted timeline of key presses and releases (`ScriptedKeys`, the `--input` format, see
docs/play.md). Like every driver this module imports nothing of SUMO, pygame or the rest of
the project: key names are plain strings (pygame's `pygame.key.name` spelling).

Controls (the mapping the play window shows):
- forward (up arrow or W): accelerate towards `top_speed` at the car's accel;
- brake (down arrow, S or space): brake at the car's decel and stay stopped;
- reverse (R): once stopped, back up at `reverse_speed` (moving, it brakes first);
- nothing held: roll on, slowing at `coast_decel` (engine drag), as a car does off the pedal.
Several at once: brake wins over reverse, reverse over forward (the safe reading).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from drivers.base import BRAKE, DriverCommand, DriverError, DriverView, Mood
from drivers.files import DATA_LIMIT, file_problem
from drivers.params import param, parse_params

EXAMPLE_KEYS = Path(str(resources.files("drivers") / "data" / "example_keys.csv"))
"""The shipped example timeline: accelerate, brake briefly before the crossing, go on."""
CONTROLS = ("forward", "reverse", "brake")
KEYS: dict[str, str] = {"up": "forward", "w": "forward", "down": "brake", "s": "brake",
                        "space": "brake", "r": "reverse"}
"""Key name -> control. Other keys do nothing."""
KEY_HELP = "up/W = forward, down/S/space = brake, R = reverse"


def control_of(keys: frozenset[str] | set[str]) -> str | None:
    """The control that a set of held keys means (None: no pedal), by the precedence above."""
    held = {KEYS[k] for k in keys if k in KEYS}
    for control in ("brake", "reverse", "forward"):
        if control in held:
            return control
    return None


class InputSource(Protocol):
    """Where the human driver's control comes from. `control` is called once per simulation
    step with what the driver sees (a live source ignores it; a script reads its time)."""

    def control(self, view: DriverView) -> str | None: ...


class ScriptedKeys:
    """A timeline of key presses and releases, relative to each trial's start, so one file
    drives every trial. CSV columns `time` (s), `key` (a key name, e.g. up, down, r) and
    `event` (press | release); blank lines and lines starting with `#` are skipped."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.events = _read_timeline(self.path)
        self.held: frozenset[str] = frozenset()

    def keys_at(self, time: float) -> frozenset[str]:
        """The keys held at `time` s into the trial (events at exactly `time` included)."""
        held: set[str] = set()
        for t, key, event in self.events:
            if t > time + 1e-9:
                break
            if event == "press":
                held.add(key)
            else:
                held.discard(key)
        return frozenset(held)

    def control(self, view: DriverView) -> str | None:
        self.held = self.keys_at(view.time)
        return control_of(self.held)


def _read_timeline(path: Path) -> tuple[tuple[float, str, str], ...]:
    problem = file_problem(path, DATA_LIMIT)
    if problem:
        raise DriverError(f"input file {path}: cannot be read (it {problem})")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise DriverError(f"input file {path}: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DriverError(f"input file {path}: cannot be read ({exc})") from None
    rows = [(n, [c.strip() for c in r]) for n, r in enumerate(csv.reader(text.splitlines()), 1)
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    expected = ["time", "key", "event"]
    if not rows or [c.lower() for c in rows[0][1][:3]] != expected:
        raise DriverError(f"input file {path}: the header must be 'time,key,event'")
    events: list[tuple[float, str, str]] = []
    for line, row in rows[1:]:
        if len(row) < 3:
            raise DriverError(f"{path}:{line}: expected time,key,event (got {len(row)} "
                              "column(s))")
        try:
            t = float(row[0])
        except ValueError:
            raise DriverError(f"{path}:{line}: time {row[0]!r} is not a number") from None
        key, event = row[1].lower(), row[2].lower()
        if not math.isfinite(t) or t < 0:
            raise DriverError(f"{path}:{line}: time must be >= 0 s (got {row[0]!r})")
        if events and t < events[-1][0]:
            raise DriverError(f"{path}:{line}: time {t:g} s is before the previous row's "
                              f"{events[-1][0]:g} s; times must not decrease")
        if key not in KEYS:
            raise DriverError(f"{path}:{line}: unknown key {row[1]!r}; "
                              f"keys: {', '.join(KEYS)}")
        if event not in ("press", "release"):
            raise DriverError(f"{path}:{line}: event must be press or release (got {row[2]!r})")
        events.append((t, key, event))
    return tuple(events)


@dataclass(frozen=True, slots=True)
class HumanParams:
    input: str = param("live", doc="'live' (the keyboard/gamepad that `moodcross play` "
                                   "gives) or a key timeline CSV (time,key,event)")
    top_speed: float = param(14.0, unit="m/s", low=0.1, high=60.0,
                             doc="speed that forward accelerates to (the car's max caps it)")
    reverse_speed: float = param(3.0, unit="m/s", low=0.1, high=10.0, doc="backing-up speed")
    coast_decel: float = param(0.5, unit="m/s^2", low=0.0, high=10.0,
                               doc="slowing with no pedal held")


class HumanDriver:
    """The paper's three controls from an input source; ignores the music (the person hears it)."""

    __slots__ = ("source", "params")

    def __init__(self, source: InputSource, params: HumanParams) -> None:
        self.source = source
        self.params = params

    def reset(self, *, mood: Mood, rng: np.random.Generator) -> None:
        Mood.parse(mood)

    def act(self, view: DriverView) -> DriverCommand:
        p = self.params
        control = self.source.control(view)
        if control == "forward":
            return DriverCommand.forward(p.top_speed)
        if control == "brake":
            return BRAKE
        if control == "reverse":
            return DriverCommand.reverse(p.reverse_speed)
        if view.own_speed < 0.0:  # released reverse: stop rather than roll back on
            return BRAKE
        return DriverCommand.forward(view.own_speed - p.coast_decel * view.dt)


def make_human_driver(params: Mapping[str, Any], rng: np.random.Generator) -> HumanDriver:
    """A person drives: forward / reverse / brake from the keyboard, a gamepad or a key script.

    Parameter `input`: 'live' (default; needs a live source, which `moodcross play` gives as
    `LiveHuman(source)`) or a CSV timeline of key presses (docs/play.md).
    """
    return _human(params, None)


@dataclass(frozen=True)
class LiveHuman:
    """The `human` driver reading `source` (a keyboard, a gamepad), as a driver factory.

    Pass it where a driver name goes (`CrossingEnv(driver=LiveHuman(keys))`): the source
    travels with the value, so two envs can read two sources. An `input` timeline among the
    parameters still takes precedence over the source.
    """

    source: InputSource

    def __call__(self, params: Mapping[str, Any], rng: np.random.Generator) -> HumanDriver:
        return _human(params, self.source)


def _human(params: Mapping[str, Any], live: InputSource | None) -> HumanDriver:
    p = parse_params(HumanParams, params, driver="human")
    if p.input != "live":
        return HumanDriver(ScriptedKeys(Path(p.input)), p)
    if live is None:
        raise DriverError("driver 'human' has no live input: run it through `moodcross play`, "
                          "give a key timeline with --driver-param input=FILE, or pass "
                          "drivers.human.LiveHuman(source) as the driver")
    return HumanDriver(live, p)
