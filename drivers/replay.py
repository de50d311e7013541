"""Replay a recorded drive from a CSV file.

Format (see docs/drivers.md): a header row, then one row per simulation step. Columns:
`time` (s, increasing by the simulation step) and `position` (m along the own route from
its start) or `speed` (m/s, negative = reversing). With both, `position` is used. Other
columns are ignored; blank lines and lines starting with `#` are skipped.

With positions, each step commands the speed that takes the car from where it actually is
to the next recorded position, so the replay corrects itself when SUMO's accel/decel limits
hold it back. Positions are relative: the car's `route_position` at the trial's first step
stands for the first row's position. With speeds, each step commands the recorded speed.
After the last row the driver holds the last speed, or brakes if it was 0.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from drivers.base import BRAKE, DriverCommand, DriverError, DriverView, Mood
from drivers.files import DATA_LIMIT, file_problem
from drivers.params import param, parse_params

EXAMPLE_REPLAY = Path(str(resources.files("drivers") / "data" / "example_replay.csv"))
"""The shipped example: a ~15 s drive over ~160 m at 0.1 s steps."""

DT_TOLERANCE = 1e-3
"""Largest accepted difference between a row's time step and the simulation step, s."""
MAX_SPEED = 100.0
"""Largest speed a replay may command or imply between two positions, m/s (360 km/h)."""
MAX_VALUE = 1e6
"""Largest accepted time (s) or position (m) in a replay file."""


@dataclass(frozen=True, slots=True)
class ReplayParams:
    file: Path = param(EXAMPLE_REPLAY, doc="CSV file with columns time and position or speed")


@dataclass(frozen=True, slots=True)
class Recording:
    """A parsed replay file."""

    path: Path
    times: tuple[float, ...]
    values: tuple[float, ...]
    column: str
    """'position' or 'speed'."""
    lines: tuple[int, ...]
    """The file's line number of each row (for error messages)."""


def _command(speed: float) -> DriverCommand:
    if -1e-9 < speed < 1e-9:
        return BRAKE
    return DriverCommand.forward(speed) if speed > 0.0 else DriverCommand.reverse(speed)


def read_recording(path: Path) -> Recording:
    """Parse and check a replay CSV; `DriverError` names the file and line of a problem."""
    path = Path(path)
    rows = _data_rows(path, _read_text(path))
    column, ti, vi = _header(path, *rows[0])
    times: list[float] = []
    values: list[float] = []
    lines: list[int] = []
    for line, row in rows[1:]:
        t = _cell(path, line, row, ti, "time")
        value = _cell(path, line, row, vi, column)
        _check_step(path, line, column, times, values, t, value)
        times.append(t)
        values.append(value)
        lines.append(line)
    if len(times) < 2:
        raise DriverError(f"replay file {path}: needs at least 2 data rows (got {len(times)})")
    return Recording(path, tuple(times), tuple(values), column, tuple(lines))


def _read_text(path: Path) -> str:
    problem = file_problem(path, DATA_LIMIT)
    if problem:
        raise DriverError(f"replay file {path}: cannot be read (it {problem})")
    try:
        return path.read_text(encoding="utf-8-sig")  # "-sig": a BOM (Excel) is no header
    except FileNotFoundError:
        raise DriverError(f"replay file {path}: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DriverError(f"replay file {path}: cannot be read ({exc})") from None


def _data_rows(path: Path, text: str) -> list[tuple[int, list[str]]]:
    """(line number, cells) of the header and each row; blank and `#` lines skipped."""
    rows = [
        (n, r)
        for n, r in enumerate(csv.reader(text.splitlines()), start=1)
        if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")
    ]
    if not rows:
        raise DriverError(
            f"replay file {path}: empty; expected a header 'time,position' "
            f"or 'time,speed' and one row per step"
        )
    return rows


def _header(path: Path, line: int, header: list[str]) -> tuple[str, int, int]:
    """The value column ('position' if given, else 'speed') and the time's and its index."""
    names = [h.strip().lower() for h in header]
    if "time" not in names or not ({"position", "speed"} & set(names)):
        missing = "'time'" if "time" not in names else "'position' or 'speed'"
        # the file's own text is not echoed: it may be any file, given by mistake
        raise DriverError(
            f"{path}:{line}: not a replay file: its header has no column {missing} "
            f"(expected a header 'time,position' or 'time,speed')"
        )
    column = "position" if "position" in names else "speed"
    return column, names.index("time"), names.index(column)


def _cell(path: Path, line: int, row: list[str], i: int, name: str) -> float:
    """Column `name` (at index `i`) of a row: a finite number within its range."""
    if i >= len(row) or not row[i].strip():
        raise DriverError(f"{path}:{line}: missing value in column {name!r}")
    try:
        value = float(row[i])
    except ValueError:
        raise DriverError(
            f"{path}:{line}: column {name!r} is not a number ({row[i].strip()[:20]!r})"
        ) from None
    if not math.isfinite(value):
        raise DriverError(f"{path}:{line}: column {name!r} is not finite "
                          f"({row[i].strip()[:20]!r})")
    limit = MAX_SPEED if name == "speed" else MAX_VALUE
    if abs(value) > limit:
        raise DriverError(f"{path}:{line}: column {name!r} is out of range ({value:g};"
                          f" allowed -{limit:g} to {limit:g})")
    return value


def _check_step(path: Path, line: int, column: str, times: list[float], values: list[float],
                t: float, value: float) -> None:
    """A row after the rows read so far: starts at 0, later in time, no impossible jump."""
    if not times and abs(t) > DT_TOLERANCE:
        raise DriverError(f"{path}:{line}: the first row's time is {t:g} s; a replay "
                          "starts at time 0 (the trial's first step)")
    if times and t <= times[-1]:
        raise DriverError(
            f"{path}:{line}: time {t:g} s is not after the previous row's "
            f"{times[-1]:g} s; times must increase"
        )
    if times and column == "position" and abs(value - values[-1]) > MAX_SPEED * (
            t - times[-1]):
        raise DriverError(f"{path}:{line}: position jumps {value - values[-1]:g} m in "
                          f"{t - times[-1]:g} s, faster than {MAX_SPEED:g} m/s")


class ReplayDriver:
    """Drives a recorded trajectory; ignores the music and the AV."""

    __slots__ = ("recording", "_checked_dt", "_commands", "_final", "_positions", "_n", "_origin")

    def __init__(self, recording: Recording) -> None:
        self.recording = recording
        self._checked_dt: float | None = None
        rec = recording
        self._n = len(rec.times)
        if rec.column == "speed":
            self._commands: tuple[DriverCommand, ...] = tuple(_command(s) for s in rec.values)
            self._positions: tuple[float, ...] = ()
            self._final = self._commands[-1]
        else:
            self._commands = ()
            self._positions = rec.values
            self._final = BRAKE  # set once the step is known (needs dt)
        self._origin: float | None = None  # route_position that stands for the first row

    def reset(self, *, mood: Mood, rng: np.random.Generator) -> None:
        Mood.parse(mood)
        self._origin = None

    def check_step(self, dt: float) -> None:
        """Refuse a recording whose rows are not `dt` apart (called before a run writes
        anything, and again at the first step)."""
        self._check_dt(dt)

    def _check_dt(self, dt: float) -> None:
        rec = self.recording
        for k in range(1, self._n):
            step = rec.times[k] - rec.times[k - 1]
            if abs(step - dt) > DT_TOLERANCE:
                raise DriverError(
                    f"{rec.path}:{rec.lines[k]}: time step {step:g} s does not match the "
                    f"simulation step {dt:g} s; record one row per step"
                )
        if rec.column == "position":
            last = (self._positions[-1] - self._positions[-2]) / dt
            self._final = _command(last)
        self._checked_dt = dt

    def act(self, view: DriverView) -> DriverCommand:
        dt = view.dt
        if self._checked_dt != dt:
            self._check_dt(dt)
        k = int(view.time / dt + 0.5)
        if self._commands:  # speeds: the row of this step, then the last row
            return self._commands[k] if k < self._n else self._final
        if k >= self._n - 1:  # positions: past the last row, hold the last speed
            return self._final
        origin = self._origin
        if origin is None:
            origin = self._origin = view.route_position - self._positions[0]
        return _command((origin + self._positions[k + 1] - view.route_position) / dt)


def make_replay_driver(params: Mapping[str, Any], rng: np.random.Generator) -> ReplayDriver:
    """Replay a recorded drive from a CSV file (time + position or speed per step).

    Parameter `file`: the CSV (default: the shipped example drive).
    """
    p = parse_params(ReplayParams, params, driver="replay")
    return ReplayDriver(read_recording(p.file))


make_replay_driver.parameters = ReplayParams  # type: ignore[attr-defined]  # its file is an input
