"""A point-mass stand-in for the world, to unit-test and calibrate drivers without SUMO.

Not the study's world: no junction geometry, no SUMO car-following. Each step the driver's
command moves the human car as SUMO would under speedMode 38 (towards the FORWARD target
within accel/decel, BRAKE to a standstill, REVERSE back by speed * dt), and a scripted AV
picks a target speed at three decision points (start, half-way to its stop line, its stop
line: the world's third point lies earlier since issue 10, docs/drivers.md "Calibration";
after a BRAKE it waits and then goes FAST). A crash is both cars inside the conflict zone.
Defaults follow the shipped crossing (`sumo_net/networks/crossing`): the human's front
bumper starts 93.9 m and the AV's 97.1 m before the conflict point, stop lines 5.6 m before
it, 4.5 x 1.8 m cars, 155.5 m to drive each, accel 3 m/s^2, decel 6 m/s^2, max 16 m/s,
FAST 14 m/s, SLOW 7 m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drivers.base import CommandKind, Driver, DriverView, Mood


@dataclass(frozen=True, slots=True)
class Crossing:
    """Geometry and kinematics of the stand-in (SI units; distances to the conflict point)."""

    dt: float = 0.1
    human_start: float = -93.9
    av_start: float = -97.1
    human_speed0: float = 0.0
    av_speed0: float = 0.0
    stopline: float = -5.6
    half_width: float = 0.9
    length: float = 4.5
    human_route: float = 155.5
    av_route: float = 155.5
    accel: float = 3.0
    decel: float = 6.0
    max_speed: float = 16.0
    max_time: float = 60.0
    speed_limit: float = 16.67  # the shipped crossing's lanes

    @property
    def clear(self) -> float:
        """Distance past the conflict point at which a car's rear has left the other's path."""
        return self.half_width + self.length

    def in_zone(self, x: float) -> bool:
        """The car's body overlaps the other car's path (front past -half_width, rear not
        yet past +half_width)."""
        return -self.half_width < x < self.clear


@dataclass(slots=True)
class ScriptedAV:
    """The AV's plan: one letter per decision point, F(AST), S(LOW) or B(RAKE).

    `plan="FSB"`: FAST at the start, SLOW from half-way, BRAKE at its stop line, then after
    `wait` seconds standing FAST. `plan="K"` keeps the initial speed for ever; `decel_at`
    makes it brake from that distance on (for scripted braking scenarios).
    """

    plan: str = "FFF"
    fast: float = 14.0
    slow: float = 7.0
    wait: float = 4.0
    decel_at: float | None = None
    _stage: int = field(default=0, init=False)
    _target: float = field(default=0.0, init=False)
    _stopped_at: float | None = field(default=None, init=False)

    def target(self, t: float, x: float, v: float, c: Crossing) -> float:
        if self.decel_at is not None and x >= self.decel_at:
            return 0.0
        if self.plan == "K":
            return v
        half = 0.5 * (c.av_start + c.stopline)  # half-way to its stop line
        if self._stage == 0:
            self._stage, self._target = 1, self._speed(self.plan[0])
        if self._stage == 1 and x >= half:
            self._stage, self._target = 2, self._speed(self.plan[1])
        if self._stage == 2 and x >= c.stopline:
            self._stage, self._target = 3, self._speed(self.plan[2])
        if self._stage == 3 and self._target == 0.0 and v < 0.01:
            if self._stopped_at is None:
                self._stopped_at = t
            elif t - self._stopped_at >= self.wait:
                self._stage, self._target = 4, self.fast
        return self._target

    def _speed(self, letter: str) -> float:
        return {"F": self.fast, "S": self.slow, "B": 0.0}[letter]


@dataclass(frozen=True, slots=True)
class Outcome:
    crashed: bool
    human_time: float | None
    """Time the human reached its route end, s (None if it did not)."""
    av_time: float | None
    human_first: bool
    """The human cleared the conflict zone before the AV."""
    trace: tuple[tuple[float, float, float, float, float, str], ...] = ()
    """(time, own_distance, own_speed, other_distance, other_speed, command kind) per step."""


def run_trial(
    driver: Driver,
    mood: Mood,
    rng: np.random.Generator,
    av: ScriptedAV | None = None,
    crossing: Crossing | None = None,
    *,
    record: bool = False,
) -> Outcome:
    """Reset `driver` under `mood` with `rng` and run one trial until both cars finish."""
    c = crossing or Crossing()
    av = av or ScriptedAV()
    driver.reset(mood=mood, rng=rng)
    hx, hv, ax, avv = c.human_start, c.human_speed0, c.av_start, c.av_speed0
    t, dt = 0.0, c.dt
    h_done = a_done = None
    human_first: bool | None = None
    trace = []
    while t < c.max_time:
        a_crossed = ax >= c.clear or a_done is not None
        view = DriverView(
            t, dt, hx, hv, ax, avv, c.human_route, hx - c.human_start, c.stopline,
            c.clear, a_crossed, a_done is not None, c.speed_limit,
        )  # fmt: skip
        cmd = driver.act(view)
        if record:
            trace.append((t, hx, hv, ax, avv, cmd.kind.value))
        kind = cmd.kind
        if kind is CommandKind.FORWARD:
            target = min(cmd.speed, c.max_speed)
            hv = max(hv, 0.0) + max(-c.decel * dt, min(c.accel * dt, target - max(hv, 0.0)))
        elif kind is CommandKind.BRAKE:
            hv = max(0.0, hv - c.decel * dt)
        elif kind is CommandKind.REVERSE:
            hv = -cmd.speed
        else:
            raise ValueError(f"the point-mass crossing cannot follow {kind}")
        at = av.target(t, ax, avv, c)
        avv += max(-c.decel * dt, min(c.accel * dt, at - avv))
        hx += hv * dt
        ax += avv * dt
        t = round(t + dt, 9)
        if human_first is None:
            if hx >= c.clear and ax < c.clear:
                human_first = True
            elif ax >= c.clear:
                human_first = False
        if c.in_zone(hx) and c.in_zone(ax):
            return Outcome(True, None, None, bool(human_first), tuple(trace))
        if h_done is None and hx - c.human_start >= c.human_route:
            h_done = t
        if a_done is None and ax - c.av_start >= c.av_route:
            a_done = t
        if h_done is not None and a_done is not None:
            break
    return Outcome(False, h_done, a_done, bool(human_first), tuple(trace))
