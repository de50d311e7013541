"""One participant's trials at the crossing: the world, the human driver and the AV's decision
loop, without any gymnasium machinery.

`CrossingEnv` (in-process), its worker processes (`sumo_net.env_worker`) and the PettingZoo
env all drive this same class, so their episodes cannot drift apart. All randomness comes from
the generator handed to `reset` (the env's `np_random`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from drivers.base import Driver, DriverCommand, Mood
from drivers.registry import DriverChoice, load_driver, make_driver
from sumo_net.errors import NetworkError
from sumo_net.spec import NetworkSpec, load_network
from sumo_net.task import ACTIONS, BRAKE, FAST, SLOW, car_reward, target_speeds
from sumo_net.timing import BRAKE_WAIT, BRAKE_WAIT_FROM
from sumo_net.world import Snapshot, World

__all__ = ["ACTIONS", "BRAKE", "BRAKE_WAIT", "BRAKE_WAIT_FROM", "FAST", "PARKED", "SLOW",
           "Trial", "car_reward", "check_brake_wait_from", "network_spec"]

PARKED = DriverCommand.forward(0.0)

SnapListener = Callable[[Snapshot], None]


@dataclass(frozen=True, slots=True, kw_only=True)
class TrialSummary:
    """A finished trial. The study's trial record copies the fields it shares with this one
    by name (moodcross.schema), so a new field here and there is a new trials.csv column.
    A field also reads by name, `summary["crashed"]`, as `info["summary"]` always has."""

    mood: str  # the music's
    sumo_seed: int
    av_time: float | None  # s from the start to the end of its route; None: not finished
    human_time: float | None
    crashed: bool
    timed_out: bool  # the trial reached the time limit with either car unfinished
    av_timed_out: bool  # that car was unfinished at the limit
    human_timed_out: bool
    av_mean_speed: float  # m/s, time-averaged while the car was on its route (0: never)
    human_mean_speed: float
    reward: float  # the AV's episode reward (`car_reward`)
    decisions: tuple[dict[str, Any], ...]  # each AV decision's point, action and time

    def __getitem__(self, name: str) -> Any:
        if name not in _SUMMARY_FIELDS:
            raise KeyError(name)
        return getattr(self, name)


_SUMMARY_FIELDS = frozenset(f.name for f in fields(TrialSummary))


def network_spec(network: NetworkSpec | str | None, av_route: Sequence[str] | None = None,
                 human_route: Sequence[str] | None = None,
                 junction: str | None = None) -> NetworkSpec:
    """The env's network from its arguments, as `--net`, `--av-route`, `--human-route` and
    `--junction` give it on the command line."""
    if isinstance(network, NetworkSpec):
        if av_route or human_route or junction is not None:
            raise NetworkError("network is a loaded NetworkSpec: its routes are fixed; pass "
                               "a path or name with av_route/human_route or junction")
        return network
    if isinstance(av_route, str) or isinstance(human_route, str):
        raise NetworkError("av_route and human_route are lists of edge IDs, not strings")
    return load_network(network, av_route=av_route, human_route=human_route,
                        junction=junction)


def check_brake_wait_from(value: str) -> None:
    if value not in BRAKE_WAIT_FROM:
        raise NetworkError(f"brake_wait_from must be one of {', '.join(BRAKE_WAIT_FROM)} "
                           f"(got {value!r})")


class Trial:
    """The simulation of one env: opens this process's libsumo `World` (only one per process)."""

    def __init__(self, spec: NetworkSpec, driver: DriverChoice = "mood",
                 driver_params: Mapping[str, Any] | None = None, driver_seed: int | None = None,
                 brake_wait_from: str = "stop") -> None:
        """`driver`: the human driver's name or its factory (`drivers.registry`)."""
        check_brake_wait_from(brake_wait_from)
        # an unknown driver fails here, not at the first reset; kept, because a participant
        # may be drawn on every seeded reset and an entry-point lookup costs ~2 ms
        self._factory = load_driver(driver)
        self.spec = spec
        self.brake_wait_from = brake_wait_from
        self._driver = driver
        self._driver_params = dict(driver_params or {})
        self.fixed_participant = driver_seed is not None
        self.driver: Driver | None = None
        if driver_seed is not None:
            self.driver = make_driver(driver, self._driver_params,
                                      np.random.default_rng(driver_seed))
        self._speeds = target_speeds(spec)
        self.rng = np.random.default_rng()
        self.world = World(spec)  # last: nothing above holds a simulation

    # -- a trial ---------------------------------------------------------------------------

    def reset(self, rng: np.random.Generator, mood: str | None,
              new_participant: bool) -> tuple[Snapshot, str, int]:
        """Start a trial; return its first snapshot, the music's mood and SUMO's seed.

        A new participant is drawn from `rng` when `new_participant` (a seeded reset) or at
        the first reset, unless `driver_seed` fixed it at construction."""
        self.rng = rng
        # Spawn the same two children on every reset, so that every reset consumes the
        # generator alike whether or not it draws a participant: same seed, same episode.
        traits_rng, trial_rng = rng.spawn(2)
        if self.driver is None:
            self.driver = make_driver(self._driver, self._driver_params, traits_rng)
        elif new_participant and not self.fixed_participant:
            # same factory and parameters as the first participant's (checked by make_driver)
            self.driver = self._factory(dict(self._driver_params), traits_rng)
        assert self.driver is not None
        self.mood = Mood.parse(mood) if mood is not None else \
            (Mood.HAPPY if rng.random() < 0.5 else Mood.SAD)
        self.sumo_seed = int(rng.integers(0, 2**31 - 1))
        self.driver.reset(mood=self.mood, rng=trial_rng)
        self.snap = self.world.reset(self.sumo_seed)
        self.decisions: list[dict[str, Any]] = []
        self.point = "start"
        self._speed_sums = [0.0, 0.0]
        self._speed_steps = [0, 0]
        self._wait_until: float | None = None
        self._action = FAST
        return self.snap, self.mood.value, self.sumo_seed

    def decide(self, action: int) -> None:
        """The AV's decision at the current decision point (`action` already validated)."""
        snap = self.snap
        self.decisions.append({"point": self.point, "action": ACTIONS[action],
                               "time": snap.time})
        self.world.set_av_target(self._speeds[action])
        self._action = action
        self._wait_until = None  # after a BRAKE: the time the next decision is due
        if action == BRAKE and self.brake_wait_from == "command":
            self._wait_until = snap.time + float(self.rng.uniform(*BRAKE_WAIT))

    def advance(self, human: DriverCommand | None = None) -> str | None:
        """One simulation step with the human's command (None: the driver plugin's); return
        the decision point reached in it ("end" when the trial is over), else None."""
        snap = self.snap
        if human is None:
            # once the human has finished, the world ignores its commands: skip the driver
            human = PARKED if snap.human_done else self.driver.act(  # type: ignore[union-attr]
                self.world.human_view())
        snap = self.snap = self.world.step(human)
        if not snap.av_done:
            self._speed_sums[0] += snap.av_speed
            self._speed_steps[0] += 1
        if not snap.human_done:
            self._speed_sums[1] += snap.human_speed
            self._speed_steps[1] += 1
        if snap.over:
            self.point = "end"
            return "end"
        point = snap.event
        if point is None and self._action == BRAKE and not snap.av_done:
            wait_until = self._wait_until
            if wait_until is None:
                if snap.av_speed == 0.0:
                    self._wait_until = snap.time + float(self.rng.uniform(*BRAKE_WAIT))
            elif snap.time >= wait_until - 1e-9:
                point = "after_brake"
        if point is not None:
            self.point = point
        return point

    def advance_snap(self, human: DriverCommand | None = None) -> tuple[Snapshot, str | None]:
        """`advance`, returning the new snapshot too (one call for a worker)."""
        point = self.advance(human)
        return self.snap, point

    def step(self, action: int, on_snap: SnapListener | None = None) -> tuple[Snapshot, str]:
        """One AV decision: simulate until the next decision point or the trial's end; return
        the last snapshot and the point reached. `on_snap` sees every simulation step."""
        self.decide(action)
        advance = self.advance
        if on_snap is None:
            while advance() is None:
                pass
        else:
            while True:
                point = advance()
                on_snap(self.snap)
                if point is not None:
                    break
        return self.snap, self.point

    def summary(self) -> TrialSummary:
        """The finished trial's summary."""
        snap = self.snap
        av_time = self.world.av_finish_time
        human_time = self.world.human_finish_time
        # The AV's reward is its own: the human still driving at the limit costs it nothing.
        av_timed_out = snap.timed_out and av_time is None
        sums, steps = self._speed_sums, self._speed_steps
        return TrialSummary(
            mood=self.mood.value,
            sumo_seed=self.sumo_seed,
            av_time=av_time,
            human_time=human_time,
            crashed=bool(snap.crashed),
            timed_out=bool(snap.timed_out),
            av_timed_out=bool(av_timed_out),
            human_timed_out=bool(snap.timed_out and human_time is None),
            av_mean_speed=sums[0] / steps[0] if steps[0] else 0.0,
            human_mean_speed=sums[1] / steps[1] if steps[1] else 0.0,
            reward=car_reward(av_time, snap.time, snap.crashed, av_timed_out,
                              self.spec.timeout_penalty),
            decisions=tuple(self.decisions),
        )

    def close(self) -> None:
        self.world.close()
