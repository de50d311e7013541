"""CrossingEnv's episodes on real SUMO: seeding, reward, time limit, BRAKE waits, the music."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from sumo_net.env import CrossingEnv
from sumo_net.spec import load_network

pytestmark = pytest.mark.usefixtures("no_world_left_open")


def play(env, seed, actions=None, options=None):
    """One episode: (observations, rewards, last info)."""
    obs, info = env.reset(seed=seed, options=options)
    trace, rewards, k = [obs], [], 0
    while True:
        action = actions[k % len(actions)] if actions else env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        assert not truncated  # the time limit is part of the task
        trace.append(obs)
        rewards.append(reward)
        k += 1
        if terminated:
            return trace, rewards, info


def same(a, b) -> bool:
    return len(a[0]) == len(b[0]) and all(np.array_equal(x, y) for x, y in
                                          zip(a[0], b[0], strict=True)) and a[1] == b[1] \
        and a[2]["summary"] == b[2]["summary"]


def test_same_seed_same_episode_different_seed_different() -> None:
    env = CrossingEnv()
    a = play(env, seed=11, actions=[0, 2, 1, 0])
    b = play(env, seed=11, actions=[0, 2, 1, 0])
    c = play(env, seed=12, actions=[0, 2, 1, 0])
    assert same(a, b) and not same(a, c)
    env.close()


@pytest.mark.parametrize("simulation", ["local", "worker"])
def test_seeded_reset_gives_the_same_episode_on_a_fresh_and_a_used_env(simulation) -> None:
    """The participant too: without driver_seed it is redrawn from the reset's seed."""
    fresh = CrossingEnv(simulation=simulation)
    a = play(fresh, seed=99, actions=[1, 0, 2])
    fresh.close()
    used = CrossingEnv(simulation=simulation)
    for seed in (5, 6):
        play(used, seed=seed, actions=[0])
    used.reset()  # an unseeded reset in between, too
    b = play(used, seed=99, actions=[1, 0, 2])
    used.close()
    assert same(a, b)


def test_in_process_and_worker_envs_give_identical_episodes_and_generators() -> None:
    local = CrossingEnv()
    worker = CrossingEnv()
    assert (local.simulation, worker.simulation) == ("local", "worker")
    for seed in (3, None, 4):
        a, b = play(local, seed, actions=[2, 0, 1]), play(worker, seed, actions=[2, 0, 1])
        assert same(a, b)
        assert local.np_random.bit_generator.state == worker.np_random.bit_generator.state
    local.close()
    worker.close()


SCRIPT = """
import json, sys
from sumo_net.env import CrossingEnv
env = CrossingEnv()
obs, _ = env.reset(seed=99)
out = [obs.tolist()]
done = False
while not done:
    obs, r, done, _, info = env.step(1)
    out.append(obs.tolist())
print(json.dumps([out, info["summary"]["reward"]]))
"""


def test_seeded_episode_is_the_same_in_another_process() -> None:
    env = CrossingEnv()
    trace, rewards, info = play(env, seed=99, actions=[1])
    env.close()
    run = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         check=True)
    other, reward = json.loads(run.stdout.strip().splitlines()[-1])
    assert other == [o.tolist() for o in trace] and reward == info["summary"]["reward"]


def test_driver_seed_fixes_the_participant_across_seeded_resets() -> None:
    """With driver_seed the participant is the same whatever the reset seeds (the study)."""
    a = CrossingEnv(driver_seed=7)
    b = CrossingEnv(driver_seed=7)
    play(b, seed=1, actions=[0])  # b has been used; its participant must not change
    assert same(play(a, seed=2, actions=[1]), play(b, seed=2, actions=[1]))
    c = CrossingEnv(driver_seed=8)
    assert not same(play(a, seed=2, actions=[1]), play(c, seed=2, actions=[1]))
    for env in (a, b, c):
        env.close()


def test_return_is_the_papers_reward_and_summary_is_complete() -> None:
    env = CrossingEnv()
    env.action_space.seed(0)
    for seed in range(8):
        _, rewards, info = play(env, seed=seed, options={"mood": "happy"})
        s = info["summary"]
        assert sum(rewards) == pytest.approx(s["reward"]) and rewards[:-1] == [0.0] * (
            len(rewards) - 1)
        if s["crashed"]:
            assert s["av_time"] is None and s["reward"] < -100
        elif not s["timed_out"]:
            assert s["reward"] == pytest.approx(-s["av_time"])
        assert s["mood"] == "happy" and s["decisions"][0]["point"] == "start"
        assert [d["time"] for d in s["decisions"]] == sorted(d["time"] for d in s["decisions"])
        assert 0 < s["av_mean_speed"] <= env.spec_net.av.max_speed
    env.close()


def short_limit(seconds: float = 4.0):
    return dataclasses.replace(load_network(), max_trial_time=seconds)


def test_time_limit_terminates_with_timed_out_and_its_penalty() -> None:
    env = CrossingEnv(short_limit())
    _, rewards, info = play(env, seed=0, actions=[1])
    s = info["summary"]
    assert info["timed_out"] and s["timed_out"] and s["av_timed_out"]
    assert sum(rewards) == pytest.approx(-4.0 - env.spec_net.timeout_penalty)
    env.close()


@pytest.mark.parametrize("spec", [None, short_limit(6.0)], ids=["full", "time-limit"])
def test_dense_and_episodic_returns_are_equal(spec) -> None:
    episodic = CrossingEnv(spec)
    dense = CrossingEnv(spec, reward_mode="dense")
    for seed in range(6):
        a = play(episodic, seed, actions=[2, 1, 0])
        b = play(dense, seed, actions=[2, 1, 0])
        assert [o.tolist() for o in a[0]] == [o.tolist() for o in b[0]]
        assert sum(b[1]) == pytest.approx(sum(a[1]), abs=1e-9)
        assert all(r < 0 for r in b[1])  # every step costs its time
    episodic.close()
    dense.close()


def test_time_limit_wrapper_on_dense_no_longer_rewards_a_cut_episode() -> None:
    """episodic: a cut episode returns 0, better than any real outcome; dense: minus the
    time it lasted, the same as the same episode's first steps when played to the end."""
    for mode in ("episodic", "dense"):
        env = gym.wrappers.TimeLimit(CrossingEnv(reward_mode=mode), max_episode_steps=2)
        full = CrossingEnv(reward_mode=mode)
        obs, _ = env.reset(seed=4)
        total = 0.0
        for _ in range(2):
            obs, r, terminated, truncated, _ = env.step(2)
            total += r
        assert truncated and not terminated
        _, rewards, _ = play(full, seed=4, actions=[2])
        if mode == "episodic":
            assert total == 0.0 > sum(rewards)
        else:
            assert total == pytest.approx(-float(obs[4])) and total < 0
            assert total == pytest.approx(sum(rewards[:2]))
        env.close()
        full.close()


def test_brake_waits_three_to_five_seconds_after_stopping() -> None:
    env = CrossingEnv(driver="sumo")
    waits = []
    for seed in range(8):
        env.reset(seed=seed)
        obs, *_, info = env.step(2)  # BRAKE at the start: already stopped, so it just waits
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


@pytest.mark.parametrize("simulation", ["local", "worker"])
def test_step_listeners_see_every_simulation_step(simulation) -> None:
    env = CrossingEnv(simulation=simulation)
    seen = []

    def listen(e, snap):
        assert e is env
        seen.append(snap.time)

    env.add_step_listener(listen)
    trace, _, _ = play(env, seed=2, actions=[0])
    dt = env.spec_net.step_length
    assert seen == pytest.approx([dt * (k + 1) for k in range(len(seen))])
    assert seen[-1] == pytest.approx(float(trace[-1][4]))
    env.remove_step_listener(listen)
    n = len(seen)
    play(env, seed=2, actions=[0])
    assert len(seen) == n
    with pytest.raises(ValueError, match="is not a listener"):
        env.remove_step_listener(listen)
    env.close()
