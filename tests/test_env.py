"""CrossingEnv against the gymnasium and Stable-Baselines3 contracts, on real SUMO."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sumo_net
from sumo_net.env import CrossingEnv
from sumo_net.errors import NetworkError

pytestmark = pytest.mark.usefixtures("no_world_left_open")


def play(env, seed, actions=None, options=None):
    obs, info = env.reset(seed=seed, options=options)
    trace, total, k = [obs], 0.0, 0
    while True:
        action = actions[k % len(actions)] if actions else env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        trace.append(obs)
        total += reward
        k += 1
        if terminated or truncated:
            return trace, total, info


@pytest.mark.parametrize("aware", [True, False])
def test_gymnasium_env_checker_passes_without_warnings(aware: bool) -> None:
    env = CrossingEnv(music_aware=aware)
    assert env.observation_space.shape == ((9,) if aware else (8,))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    env.close()


def test_stable_baselines3_env_checker_passes() -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = CrossingEnv()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
    env.close()


def test_sb3_dqn_trains_on_the_registered_env() -> None:
    from stable_baselines3 import DQN

    env = gym.make(sumo_net.ENV_ID)
    model = DQN("MlpPolicy", env, learning_starts=50, train_freq=4, buffer_size=1000,
                policy_kwargs={"net_arch": [32, 32]}, seed=0, verbose=0)
    model.learn(total_timesteps=300)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(int(action))
    env.close()


def test_same_seed_same_episode_different_seed_different() -> None:
    env = CrossingEnv()
    env.action_space.seed(5)
    a = play(env, seed=11, actions=[0, 2, 1, 0])
    b = play(env, seed=11, actions=[0, 2, 1, 0])
    c = play(env, seed=12, actions=[0, 2, 1, 0])
    assert len(a[0]) == len(b[0])
    assert all(np.array_equal(x, y) for x, y in zip(a[0], b[0], strict=True))
    assert a[2]["summary"] == b[2]["summary"]
    assert a[2]["summary"] != c[2]["summary"]
    env.close()


def test_return_is_the_papers_reward_and_summary_is_complete() -> None:
    env = CrossingEnv()
    env.action_space.seed(0)
    crashes = 0
    for seed in range(12):
        _, total, info = play(env, seed=seed, options={"mood": "happy"})
        s = info["summary"]
        t = s["av_time"] if s["av_time"] is not None else info.get("elapsed", None)
        assert total == pytest.approx(s["reward"])
        if s["crashed"]:
            crashes += 1
            assert s["av_time"] is None and s["reward"] < -100
        elif s["timed_out"]:
            assert s["reward"] == pytest.approx(-env.spec_net.max_trial_time - 100.0)
        else:
            assert total == pytest.approx(-t)
        assert s["mood"] == "happy" and s["decisions"][0]["point"] == "start"
        assert [d["time"] for d in s["decisions"]] == sorted(d["time"] for d in s["decisions"])
        assert 0 < s["av_mean_speed"] <= env.spec_net.av.max_speed
    env.close()


def test_brake_waits_three_to_five_seconds_after_stopping() -> None:
    env = CrossingEnv(driver="sumo")
    waits = []
    for seed in range(8):
        env.reset(seed=seed)
        obs, *_ , info = env.step(2)  # BRAKE at the start: already stopped, so it just waits
        assert info["point"] == "after_brake"
        waits.append(float(obs[4]))
        assert obs[2] == 0.0
    assert all(3.0 <= w <= 5.1 for w in waits) and len(set(waits)) > 1
    env.close()


def test_mood_option_sets_the_music_flag() -> None:
    env = CrossingEnv()
    assert env.reset(seed=1, options={"mood": "happy"})[0][8] == 1.0
    assert env.reset(seed=1, options={"mood": "sad"})[0][8] == 0.0
    with pytest.raises(Exception, match="unknown mood"):
        env.reset(seed=1, options={"mood": "angry"})
    env.close()


def test_async_vector_env_runs() -> None:
    envs = gym.make_vec(sumo_net.ENV_ID, num_envs=2, vectorization_mode="async")
    obs, _ = envs.reset(seed=3)
    assert obs.shape == (2, 9)
    for _ in range(6):
        obs, rewards, term, trunc, _ = envs.step(envs.action_space.sample())
    assert obs.shape == (2, 9)
    envs.close()


def test_sync_vector_env_raises_a_clear_error() -> None:
    with pytest.raises(NetworkError, match="vectorization_mode='async'"):
        gym.make_vec(sumo_net.ENV_ID, num_envs=2, vectorization_mode="sync")


def test_rgb_array_shows_the_cars_moving() -> None:
    env = gym.make(sumo_net.ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    env.step(0)
    second = env.render()
    assert first.shape == second.shape and first.shape[2] == 3 and first.dtype == np.uint8
    blue = lambda img: np.argwhere((img[..., 2] > 200) & (img[..., 0] < 60))  # noqa: E731
    red = lambda img: np.argwhere((img[..., 0] > 200) & (img[..., 2] < 60))  # noqa: E731
    assert len(blue(first)) and len(red(first)) and len(blue(second)) and len(red(second))
    assert blue(second)[:, 1].mean() > blue(first)[:, 1].mean() + 5  # the AV moved east
    assert red(second)[:, 0].mean() < red(first)[:, 0].mean() - 5  # the human moved north
    env.close()
