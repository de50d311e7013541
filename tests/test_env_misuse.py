"""Every misuse of CrossingEnv gets one clear error naming what was wrong; nothing is
silently coerced."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.error import ClosedEnvironmentError, InvalidAction, ResetNeeded

from drivers.base import DriverError
from sumo_net.env import CrossingEnv
from sumo_net.errors import NetworkError

# (no `no_world_left_open` here: the module's env fixture closes its own world)

BAD_ACTIONS = [
    ("FAST", "got 'FAST' of type str"),
    (float("nan"), "got nan of type float"),
    (1.5, "got 1.5 of type float"),
    (1.0, "got 1.0 of type float"),
    (2.9, "got 2.9 of type float"),
    (True, "got True of type bool"),
    (np.bool_(False), "of type bool"),
    (np.float32(1), "of type float32"),
    (np.array([0, 1]), r"got an array of shape \(2,\)"),
    (np.array([1]), r"got an array of shape \(1,\)"),
    (np.array(1.0), "of type ndarray"),
    (3, r"got 3\)"),
    (-1, r"got -1\)"),
    (None, "got None of type NoneType"),
]


@pytest.fixture(scope="module", params=["local", "worker"])
def env(request):
    env = CrossingEnv(simulation=request.param)
    yield env
    env.close()


@pytest.mark.parametrize(("action", "message"), BAD_ACTIONS,
                         ids=[repr(a) for a, _ in BAD_ACTIONS])
def test_invalid_actions_are_refused(env, action, message) -> None:
    env.reset(seed=0)
    with pytest.raises(InvalidAction, match=r"action must be .*0 \(FAST\), 1 \(SLOW\) or 2 "
                                            r"\(BRAKE\) \(.*" + message):
        env.step(action)
    # the env is still usable, and valid integer forms are taken as they are
    for ok in (1, np.int64(1), np.array(1)):
        env.reset(seed=0)
        obs, *_ = env.step(ok)
        assert obs[4] > 0


def test_unknown_reset_options_are_refused(env) -> None:
    with pytest.raises(ValueError, match="unknown reset option 'moood'; valid: 'mood'"):
        env.reset(seed=0, options={"moood": "sad"})
    with pytest.raises(DriverError, match="unknown mood 'angry'"):
        env.reset(seed=0, options={"mood": "angry"})


def test_step_before_reset_and_after_the_end() -> None:
    env = CrossingEnv()
    with pytest.raises(ResetNeeded, match=r"step\(\) called before reset\(\)"):
        env.step(0)
    with pytest.raises(ResetNeeded, match=r"render\(\) called before reset\(\)"):
        env.render()
    env.reset(seed=0)
    done = False
    while not done:
        _, _, done, _, _ = env.step(0)
    with pytest.raises(ResetNeeded, match="after the episode ended"):
        env.step(0)
    env.close()


@pytest.mark.parametrize("simulation", ["local", "worker"])
def test_use_after_close(simulation) -> None:
    env = CrossingEnv(simulation=simulation)
    env.reset(seed=0)
    env.close()
    env.close()  # closing twice is fine
    for call, what in ((lambda: env.step(0), "step"), (lambda: env.reset(seed=0), "reset"),
                       (env.render, "render")):
        with pytest.raises(ClosedEnvironmentError, match=rf"{what}\(\) called after close"):
            call()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"reward_mode": "sparse"}, "reward_mode must be one of episodic, dense"),
    ({"render_mode": "ansi"}, "render_mode must be None or one of human, rgb_array"),
    ({"brake_wait_from": "later"}, "brake_wait_from must be one of stop, command"),
    ({"simulation": "thread"}, "simulation must be one of auto, local, worker"),
])
def test_bad_constructor_arguments(kwargs, message) -> None:
    with pytest.raises(NetworkError, match=message):
        CrossingEnv(**kwargs)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"music_aware": "no"}, "music_aware must be True or False (got 'no' of type str)"),
    ({"music_aware": 1}, "music_aware must be True or False (got 1 of type int)"),
    ({"driver_seed": 1.5}, "driver_seed must be None or an integer >= 0 (got 1.5"),
    ({"driver_seed": True}, "driver_seed must be None or an integer >= 0 (got True"),
    ({"driver_seed": -1}, "driver_seed must be >= 0"),
    ({"driver": 3}, "driver must be a driver name or a driver factory (got 3 of type int)"),
    ({"driver_params": [("x", 1)]}, "driver_params must be None or a mapping"),
    ({"network": 3}, "network must be None, a NetworkSpec"),
    ({"reward_mode": None}, "reward_mode must be a string"),
    ({"driver": "mod"}, "unknown driver 'mod'"),
    ({"driver": "replay", "driver_params": {"file": "gone.csv"}}, "gone.csv: not found"),
])
def test_bad_arguments_are_value_errors_naming_the_argument(kwargs, message) -> None:
    """Gymnasium users catch ValueError: every argument error is one, never coerced."""
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        CrossingEnv(**kwargs)


def test_an_unknown_mood_in_reset_options_is_a_value_error(env) -> None:
    with pytest.raises(ValueError, match="unknown mood 'angry'"):
        env.reset(seed=0, options={"mood": "angry"})
