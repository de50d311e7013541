"""The crossing task that both envs stand on: what the agents observe, how their actions are
read, what they are paid (episodic or dense) and which reset options they take.

`CrossingEnv` (gymnasium: the AV decides, a driver plugin drives the human car) and
`CrossingParallelEnv` (PettingZoo: both cars are agents) differ only in who acts and how
often; everything here is written once for both.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from operator import attrgetter
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.error import InvalidAction

from av_agent.observation import MUSIC, OBS_SIZE, OBSERVATION, UNAWARE_INPUTS
from drivers.base import BRAKE as HUMAN_BRAKE
from drivers.base import DriverCommand, Mood
from sumo_net.errors import NetworkError
from sumo_net.spec import NetworkSpec
from sumo_net.world import Snapshot

__all__ = ["ACTIONS", "BRAKE", "CRASH_PENALTY", "FAST", "HUMAN_ACTIONS", "OBSERVATION",
           "RESET_OPTIONS", "REWARD_MODES", "SLOW", "EpisodeReward", "action_index",
           "car_reward", "check_reward_mode", "human_commands", "mood_option", "music_flag",
           "observation", "observation_scale", "observation_space", "target_speeds"]

# -- observation -------------------------------------------------------------------------------

# Every field but the music flag (the last) is the snapshot's attribute of the same name.
_SNAPSHOT_FIELDS = attrgetter(*OBSERVATION[:MUSIC])


def observation_space(spec: NetworkSpec, music_aware: bool) -> gym.spaces.Box:
    """The observation's `Box`: 9 values, or the first 8 without the music flag."""
    bounds = _bounds(spec)
    n = OBS_SIZE if music_aware else UNAWARE_INPUTS
    low = np.array([bounds[name][0] for name in OBSERVATION[:n]], dtype=np.float32)
    high = np.array([bounds[name][1] for name in OBSERVATION[:n]], dtype=np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


def music_flag(mood: str) -> float:
    """The observation's `happy` value for a trial's mood (set once per reset)."""
    return 1.0 if mood == Mood.HAPPY.value else 0.0


def observation(s: Snapshot, happy: float, box: gym.spaces.Box) -> np.ndarray:
    """The observation vector (fields: `av_agent.observation`), 8 or 9 values as `box`;
    `happy` is `music_flag` of the trial's mood."""
    values = (*_SNAPSHOT_FIELDS(s), happy)
    obs = np.asarray(values[:box.shape[0]], dtype=np.float32)
    return np.clip(obs, box.low, box.high)


def _bounds(spec: NetworkSpec) -> dict[str, tuple[float, float]]:
    av, hu = spec.av_path, spec.human_path
    top = spec.human.max_speed
    return {"av_pos": (-spec.av_conflict, av.length - spec.av_conflict),
            "human_pos": (-spec.human_conflict, hu.length - spec.human_conflict),
            "av_speed": (0.0, spec.av.max_speed), "human_speed": (-top, top),
            "time": (0.0, spec.max_trial_time), "av_done": (0, 1), "human_done": (0, 1),
            "crashed": (0, 1), "happy": (0, 1)}


def observation_scale(spec: NetworkSpec) -> tuple[float, ...]:
    """Fixed per-feature scales for a Q-network's inputs: positions by route length, speeds
    by max speed, time by max trial time, flags by 1 (never running statistics)."""
    scale = {"av_pos": spec.av_path.length, "human_pos": spec.human_path.length,
             "av_speed": spec.av.max_speed, "human_speed": spec.human.max_speed,
             "time": spec.max_trial_time}
    return tuple(scale.get(name, 1.0) for name in OBSERVATION)


# -- actions -----------------------------------------------------------------------------------

ACTIONS = ("FAST", "SLOW", "BRAKE")  # the AV's, at its decision points
FAST, SLOW, BRAKE = range(3)
HUMAN_ACTIONS = ("FORWARD", "REVERSE", "BRAKE")  # the human car's, as an agent (PettingZoo)


def target_speeds(spec: NetworkSpec) -> tuple[float, float, float]:
    """The AV's target speed for each of `ACTIONS` (BRAKE: stop)."""
    return (spec.fast_speed, spec.slow_speed, 0.0)


def human_commands(forward_speed: float, reverse_speed: float) -> tuple[DriverCommand, ...]:
    """The human car's command for each of `HUMAN_ACTIONS`."""
    return (DriverCommand.forward(forward_speed), DriverCommand.reverse(reverse_speed),
            HUMAN_BRAKE)


def action_index(action: Any, names: tuple[str, ...] = ACTIONS) -> int:
    """The action as an int index of `names`, or `InvalidAction` naming what was given (never
    coerced: floats, bools, strings and arrays other than 0-d integer ones are refused)."""
    given = action
    named = [f"{k} ({name})" for k, name in enumerate(names)]
    choices = ", ".join(named[:-1]) + " or " + named[-1]
    if isinstance(action, np.ndarray):
        if action.shape != ():
            raise InvalidAction(f"action must be one integer {choices} "
                                f"(got an array of shape {action.shape})")
        action = action[()]
    if isinstance(action, bool | np.bool_) or not isinstance(action, int | np.integer):
        raise InvalidAction(f"action must be an integer {choices} "
                            f"(got {given!r} of type {type(given).__name__})")
    if not 0 <= action < len(names):
        raise InvalidAction(f"action must be {choices} (got {action})")
    return int(action)


# -- reward ------------------------------------------------------------------------------------

CRASH_PENALTY = 100.0  # the paper's r = -t - 100 * crashed
REWARD_MODES = ("episodic", "dense")


def car_reward(finish_time: float | None, elapsed: float, crashed: bool, timed_out: bool,
               timeout_penalty: float) -> float:
    """A car's episode reward: minus its completion time (the elapsed time if it did not
    finish), minus the crash penalty, minus the timeout penalty if it was itself unfinished
    at the limit."""
    t = finish_time if finish_time is not None else elapsed
    return -t - CRASH_PENALTY * float(crashed) - timeout_penalty * float(timed_out)


def check_reward_mode(mode: str) -> None:
    if mode not in REWARD_MODES:
        raise NetworkError(f"reward_mode must be one of {', '.join(REWARD_MODES)} "
                           f"(got {mode!r})")


class EpisodeReward:
    """What each car (`"av"`, `"human"`) is paid in one episode under a reward mode.

    The episode's return is `car_reward` either way. `"episodic"` pays it all on the last
    step; `"dense"` pays minus the time each step took while the car still drives, and the
    rest (the crash and timeout penalties) on the last step."""

    def __init__(self, mode: str, cars: Sequence[str]) -> None:
        check_reward_mode(mode)
        self.dense = mode == "dense"
        self.paid = dict.fromkeys(cars, 0.0)

    def step(self, before: Snapshot, after: Snapshot) -> dict[str, float]:
        """The rewards of a step that did not end the episode."""
        if not self.dense:
            return dict.fromkeys(self.paid, 0.0)
        dt = before.time - after.time
        # a car that has finished earns nothing more: its time is already fixed
        rewards = {car: 0.0 if getattr(before, f"{car}_done") else dt for car in self.paid}
        for car, r in rewards.items():
            self.paid[car] += r
        return rewards

    def end(self, summary: Mapping[str, Any], last: Snapshot,
            timeout_penalty: float) -> dict[str, float]:
        """The rewards of the episode's last step, from the trial's summary."""
        totals = {car: car_reward(summary[f"{car}_time"], last.time, last.crashed,
                                  summary[f"{car}_timed_out"], timeout_penalty)
                  for car in self.paid}
        if self.dense:
            return {car: totals[car] - self.paid[car] for car in totals}
        return totals


# -- reset options -----------------------------------------------------------------------------

RESET_OPTIONS = ("mood",)


def mood_option(options: Mapping[str, Any] | None, unknown: str = "raise") -> str | None:
    """The `mood` of reset options (None: draw it). Unknown keys raise `ValueError`, or with
    `unknown="warn"` are ignored with a warning."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict (got {type(options).__name__})")
    extra = sorted(set(options) - set(RESET_OPTIONS))
    if extra:
        valid = ", ".join(map(repr, RESET_OPTIONS))
        if unknown != "warn":
            raise ValueError(f"unknown reset option {', '.join(map(repr, extra))}; valid: "
                             f"{valid}")
        warnings.warn(f"unknown reset option {', '.join(map(repr, extra))} ignored; valid: "
                      f"{valid}", stacklevel=3)
    mood = options.get("mood")
    return None if mood is None else Mood.parse(mood).value
