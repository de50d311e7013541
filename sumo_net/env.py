"""`CrossingEnv`: the crossing as a gymnasium environment, and the study's own engine."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from drivers.base import Driver, DriverCommand, Mood
from drivers.registry import load_driver, make_driver
from sumo_net.errors import NetworkError
from sumo_net.spec import NetworkSpec, load_network
from sumo_net.world import Snapshot, World, WorldAlreadyOpen

if TYPE_CHECKING:
    from sumo_net.render import Renderer

ACTIONS = ("FAST", "SLOW", "BRAKE")
FAST, SLOW, BRAKE = range(3)
OBSERVATION = ("av_pos", "human_pos", "av_speed", "human_speed", "time", "av_done",
               "human_done", "crashed", "happy")
BRAKE_WAIT = (3.0, 5.0)  # s, the paper's "randomized duration of 3-5 seconds"
# When the 3-5 s wait after a BRAKE starts: "stop" (once the AV has stopped, the paper's "after
# waiting": docs/design.md) or "command" (from the BRAKE command itself).
BRAKE_WAIT_FROM = ("stop", "command")
_PARKED = DriverCommand.forward(0.0)


class CrossingEnv(gym.Env):
    """Two cars at one SUMO crossing: the agent drives the AV, a driver plugin the human car.

    One `step` is one AV decision (the paper's decision points). Between decisions SUMO
    advances in steps of the spec's `step_length`, the human driver acting on every one.

    ## Actions: `Discrete(3)`
    | action | name  | AV target speed |
    |--------|-------|-----------------|
    | 0      | FAST  | spec `fast_speed` (default 14 m/s) |
    | 1      | SLOW  | spec `slow_speed` (default 7 m/s) |
    | 2      | BRAKE | 0: brake at the AV's decel, wait 3-5 s (uniform) once stopped, decide again |

    ## Observation: `Box(float32)` of 9 values (8 with `music_aware=False`)
    | index | name        | unit | meaning |
    |-------|-------------|------|---------|
    | 0 | av_pos      | m   | AV front's signed distance to the conflict point (< 0: before) |
    | 1 | human_pos   | m   | the same for the human car |
    | 2 | av_speed    | m/s | AV speed |
    | 3 | human_speed | m/s | human speed (negative while reversing) |
    | 4 | time        | s   | elapsed trial time |
    | 5 | av_done     | 0/1 | the AV reached the end of its route |
    | 6 | human_done  | 0/1 | the human reached the end of its route |
    | 7 | crashed     | 0/1 | the two cars collided |
    | 8 | happy       | 0/1 | the music's mood pool: 1 happy, 0 sad (music-aware only) |
    Positions are the paper's "position along the axis" generalised to any network; bounds
    come from the spec (route lengths, max speeds, max trial time).

    ## Decision points
    `start` (reset), `mid` (the AV passes half-way to its stop line), `stopline` (it reaches the
    stop line) and `after_brake` (the end of a BRAKE's wait). `info["point"]` names the point
    of the returned observation.

    ## Reward and episode end
    0 on every intermediate step; on the last, `-t - 100 * crashed` with `t` the AV's
    completion time (the elapsed time if it did not finish), so an episode's return is the
    paper's reward `r = -t - crashed * 100`. When the AV itself has not finished by the
    spec's `max_trial_time` (the paper's trials had no time limit) it also loses the spec's
    `timeout_penalty` (default 100: never crossing is as bad as a crash; 0 gives plain -t);
    a human still driving at the limit costs the AV nothing.
    `terminated` when both cars finished or they crashed; `truncated` at `max_trial_time`.
    The final `info["summary"]` holds the trial summary (completion times, crashed, timed
    out, mean speeds, each decision).

    ## Arguments
    - `network`: a `NetworkSpec`, a shipped network name, a spec `.toml` path (default: the
      shipped crossing).
    - `driver`, `driver_params`: the human-driver plugin and its parameters (default `mood`).
    - `music_aware`: observe the music flag (9 values) or not (8).
    - `driver_seed`: seeds the participant's traits; None draws it from the first reset's
      generator.
    - `render_mode`: None or "rgb_array" (a top-down image; no display needed).
    - `brake_wait_from`: when the 3-5 s wait after a BRAKE starts: "stop" (once the AV
      stands still; default) or "command" (at the BRAKE itself).

    `reset(options={"mood": "happy" | "sad"})` fixes the trial's music; absent, it is drawn.
    libsumo runs one simulation per process: use `vectorization_mode="async"` for vector envs.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        network: NetworkSpec | str | None = None,
        driver: str = "mood",
        driver_params: Mapping[str, Any] | None = None,
        music_aware: bool = True,
        driver_seed: int | None = None,
        render_mode: str | None = None,
        brake_wait_from: str = "stop",
    ) -> None:
        if brake_wait_from not in BRAKE_WAIT_FROM:
            raise NetworkError(f"brake_wait_from must be one of {', '.join(BRAKE_WAIT_FROM)} "
                               f"(got {brake_wait_from!r})")
        self.brake_wait_from = brake_wait_from
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise NetworkError(f"render_mode must be None or 'rgb_array' (got {render_mode!r})")
        self.spec_net = network if isinstance(network, NetworkSpec) else load_network(network)
        self.render_mode = render_mode
        self.music_aware = bool(music_aware)
        load_driver(driver)  # an unknown driver fails here, not at the first reset
        self._driver_name = driver
        self._driver_params = dict(driver_params or {})
        self._driver: Driver | None = None
        if driver_seed is not None:
            self._driver = make_driver(driver, self._driver_params,
                                       np.random.default_rng(driver_seed))
        spec = self.spec_net
        self._speeds = (spec.fast_speed, spec.slow_speed, 0.0)
        self.action_space = gym.spaces.Discrete(3)
        low, high = _bounds(spec)
        n = 9 if self.music_aware else 8
        self._box = gym.spaces.Box(low[:n], high[:n], dtype=np.float32)
        self.observation_space = self._box
        try:
            self._world = World(spec)
        except WorldAlreadyOpen:
            raise NetworkError(
                "another CrossingEnv (or World) is already open in this process: libsumo runs "
                "one simulation per process, so gymnasium's sync vector env would silently "
                "share one simulation between its envs; use gymnasium.make_vec(..., "
                "vectorization_mode='async') or close the other env first") from None
        self._renderer: Renderer | None = None
        self._snap: Snapshot | None = None
        self._step_listeners: list[Callable[[CrossingEnv, Snapshot], None]] = []

    def add_step_listener(self, fn: Callable[[CrossingEnv, Snapshot], None]) -> None:
        """Call `fn(env, snapshot)` after every simulation step (e.g. to pace and draw)."""
        self._step_listeners.append(fn)

    def remove_step_listener(self, fn: Callable[[CrossingEnv, Snapshot], None]) -> None:
        self._step_listeners.remove(fn)

    # -- gymnasium API -----------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        # Spawn the same two children on every reset, so that the first reset (which also
        # draws the participant's traits when no driver_seed was given) and every later one
        # consume the generator alike: same seed, same episode.
        traits_rng, trial_rng = rng.spawn(2)
        if self._driver is None:
            self._driver = make_driver(self._driver_name, self._driver_params, traits_rng)
        mood = (options or {}).get("mood")
        self.mood = Mood.parse(mood) if mood is not None else \
            (Mood.HAPPY if rng.random() < 0.5 else Mood.SAD)
        self._happy = 1.0 if self.mood is Mood.HAPPY else 0.0
        self.sumo_seed = int(rng.integers(0, 2**31 - 1))
        self._driver.reset(mood=self.mood, rng=trial_rng)
        self._snap = self._world.reset(self.sumo_seed)
        self._decisions: list[dict[str, Any]] = []
        self._point = "start"
        self._speed_sums = [0.0, 0.0]
        self._speed_steps = [0, 0]
        return self._observe(), {"point": self._point, "mood": self.mood.value}

    def step(self, action):
        if self._snap is None or self._snap.over:
            raise NetworkError("step() called before reset() or after the episode ended")
        action = int(action)
        if not 0 <= action < 3:
            raise NetworkError(f"action must be 0 (FAST), 1 (SLOW) or 2 (BRAKE) (got {action})")
        snap, world, driver = self._snap, self._world, self._driver
        self._decisions.append({"point": self._point, "action": ACTIONS[action],
                                "time": snap.time})
        world.set_av_target(self._speeds[action])
        wait_until = None  # after a BRAKE: the time the next decision is due
        if action == BRAKE and self.brake_wait_from == "command":
            wait_until = snap.time + float(self.np_random.uniform(*BRAKE_WAIT))
        sums, steps = self._speed_sums, self._speed_steps
        point = None
        while point is None:
            # once the human has finished, the world ignores its commands: skip the driver
            snap = world.step(_PARKED if snap.human_done else driver.act(world.human_view()))
            for listener in self._step_listeners:
                listener(self, snap)
            if not snap.av_done:
                sums[0] += snap.av_speed
                steps[0] += 1
            if not snap.human_done:
                sums[1] += snap.human_speed
                steps[1] += 1
            if snap.over:
                break
            if snap.event is not None:
                point = snap.event
            elif action == BRAKE and not snap.av_done:
                if wait_until is None and snap.av_speed == 0.0:
                    wait_until = snap.time + float(self.np_random.uniform(*BRAKE_WAIT))
                elif wait_until is not None and snap.time >= wait_until - 1e-9:
                    point = "after_brake"
        self._snap = snap
        self._point = point or "end"
        terminated = snap.crashed or (snap.av_done and snap.human_done)
        truncated = snap.timed_out
        info: dict[str, Any] = {"point": self._point, "mood": self.mood.value}
        reward = 0.0
        if snap.over:
            summary = self._summary(snap)
            reward = summary["reward"]
            info["summary"] = summary
        return self._observe(), reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from sumo_net.render import Renderer

            self._renderer = Renderer(self.spec_net)
        av, human = self._world.av, self._world.human
        return self._renderer.draw(None if av.done else av.arc,
                                   None if human.done else human.arc)

    def close(self) -> None:
        world: World | None = getattr(self, "_world", None)
        if world is not None:
            world.close()
            del self._world

    # -- internals ---------------------------------------------------------------------------

    def _observe(self) -> np.ndarray:
        s = self._snap
        assert s is not None  # reset() came first
        values = [s.av_pos, s.human_pos, s.av_speed, s.human_speed, s.time,
                  float(s.av_done), float(s.human_done), float(s.crashed)]
        if self.music_aware:
            values.append(self._happy)
        obs = np.asarray(values, dtype=np.float32)
        return np.clip(obs, self._box.low, self._box.high)

    def _summary(self, snap) -> dict[str, Any]:
        av_time = self._world.av_finish_time
        human_time = self._world.human_finish_time
        t = av_time if av_time is not None else snap.time
        # The AV's reward is its own: the human still driving at the limit costs it nothing.
        av_timed_out = snap.timed_out and av_time is None
        sums, steps = self._speed_sums, self._speed_steps
        return {
            "mood": self.mood.value,
            "sumo_seed": self.sumo_seed,
            "av_time": av_time,
            "human_time": human_time,
            "crashed": bool(snap.crashed),
            "timed_out": bool(snap.timed_out),
            "av_timed_out": bool(av_timed_out),
            "human_timed_out": bool(snap.timed_out and human_time is None),
            "av_mean_speed": sums[0] / steps[0] if steps[0] else 0.0,
            "human_mean_speed": sums[1] / steps[1] if steps[1] else 0.0,
            "reward": -t - 100.0 * float(snap.crashed)
            - self.spec_net.timeout_penalty * float(av_timed_out),
            "decisions": list(self._decisions),
        }


def _bounds(spec: NetworkSpec) -> tuple[np.ndarray, np.ndarray]:
    av, hu = spec.av_path, spec.human_path
    low = np.array([-spec.av_conflict, -spec.human_conflict, 0.0, -spec.human.max_speed, 0.0,
                    0, 0, 0, 0], dtype=np.float32)
    high = np.array([av.length - spec.av_conflict, hu.length - spec.human_conflict,
                     spec.av.max_speed, spec.human.max_speed, spec.max_trial_time, 1, 1, 1, 1],
                    dtype=np.float32)
    return low, high


def observation_scale(spec: NetworkSpec) -> tuple[float, ...]:
    """Fixed per-feature scales for a Q-network's inputs: positions by route length, speeds
    by max speed, time by max trial time, flags by 1 (never running statistics)."""
    return (spec.av_path.length, spec.human_path.length, spec.av.max_speed,
            spec.human.max_speed, spec.max_trial_time, 1.0, 1.0, 1.0, 1.0)
