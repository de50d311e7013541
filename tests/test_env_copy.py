"""Copies of an env (pickle, deepcopy) and forked children: a copy is a new env built from
the same constructor arguments with a simulation of its own, never the original's; a forked
child's exit leaves its parent's simulation alone. Both the gymnasium and the PettingZoo
env, in-process and in a worker."""

from __future__ import annotations

import copy
import os
import pickle
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import sumo_net  # noqa: F401  (registers the env)
from sumo_net.env import CrossingEnv

pytest.importorskip("pettingzoo")
from sumo_net.pz import CrossingParallelEnv  # noqa: E402

ACTIONS = (2, 0, 1, 0, 0)


def _play(env, seed: int, actions=ACTIONS) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, _, done, _, _ = env.step(a)
        out.append(obs)
        if done:
            break
    return out


@pytest.fixture
def reference():
    """Observations of a fresh env (in a worker) for seed 3, one BRAKE then FAST/SLOW."""
    env = gym.make("moodcross/Crossing-v0", driver_seed=1, simulation="worker")
    try:
        yield _play(env, 3)
    finally:
        env.close()


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copy_of_an_in_process_env_has_its_own_simulation(how, reference,
                                                            no_world_left_open):
    env = gym.make("moodcross/Crossing-v0", driver_seed=1)
    try:
        assert env.unwrapped.simulation == "local"
        env.reset(seed=3)
        c = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
        try:
            assert c.unwrapped.simulation == "worker"  # this process holds the original's
            assert c.spec is not None and c.spec.id == env.spec.id
            with pytest.raises(ResetNeeded):
                c.step(2)  # a copy starts unreset: it continues no episode
            # the original's episode goes on untouched
            obs = [env.step(a)[0] for a in ACTIONS[: len(reference) - 1]]
            np.testing.assert_array_equal(np.array(obs), np.array(reference[1:]))
            # and the copy plays the same episode from the same seed
            np.testing.assert_array_equal(np.array(_play(c, 3)), np.array(reference))
        finally:
            c.close()
    finally:
        env.close()


def test_a_worker_env_pickles_and_its_copy_gets_another_worker(reference):
    env = gym.make("moodcross/Crossing-v0", driver_seed=1, simulation="worker")
    c = pickle.loads(pickle.dumps(env))
    try:
        assert c.unwrapped.simulation == "worker" and c.unwrapped._trial is not \
            env.unwrapped._trial
        env.reset(seed=3)
        np.testing.assert_array_equal(np.array(_play(c, 3)), np.array(reference))
        env.step(2)  # the original's worker still answers
    finally:
        c.close()
        env.close()


def test_a_copy_keeps_the_constructor_arguments(tmp_path):
    env = CrossingEnv(driver="mood-blind", music_aware=False, reward_mode="dense",
                      brake_wait_from="command", driver_seed=4, simulation="worker")
    c = copy.deepcopy(env)
    try:
        for name in ("reward_mode", "brake_wait_from", "music_aware"):
            assert getattr(c, name) == getattr(env, name)
        assert c.observation_space == env.observation_space
        np.testing.assert_array_equal(np.array(_play(c, 5)), np.array(_play(env, 5)))
    finally:
        c.close()
        env.close()


@pytest.mark.parametrize("simulation", ["local", "worker"])
def test_pettingzoo_env_copies(simulation, no_world_left_open):
    env = CrossingParallelEnv(simulation=simulation, reward_mode="dense")
    try:
        env.reset(seed=2)
        for c in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
            try:
                assert c.agents == [] and c.reward_mode == "dense"
                with pytest.raises(ResetNeeded):
                    c.step({"av": 0, "human": 0})
                a, _ = c.reset(seed=7)
                b, _ = env.reset(seed=7)
                for _ in range(30):
                    a = c.step({"av": 0, "human": 0})[0]
                    b = env.step({"av": 0, "human": 0})[0]
                np.testing.assert_array_equal(a["av"], b["av"])
            finally:
                c.close()
    finally:
        env.close()


FORK_SCRIPT = """
import json, os, sys
import gymnasium as gym
import numpy as np
import sumo_net

env = gym.make("moodcross/Crossing-v0", driver_seed=1)
env.reset(seed=3)
pid = os.fork()
if pid == 0:
    try:
        env.reset(seed=0)
        refused = ""
    except Exception as exc:
        refused = str(exc)
    print(json.dumps({"child_refused": refused}), flush=True)
    sys.exit(0)  # a normal exit: atexit handlers and finalizers run in the child
_, status = os.waitpid(pid, 0)
steps = [env.step(a)[0].tolist() for a in (2, 0)]
env.reset(seed=3)
again = [env.step(a)[0].tolist() for a in (2, 0)]
print(json.dumps({"child_exit": os.waitstatus_to_exitcode(status), "steps": steps,
                  "again": again}))
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_a_forked_child_exiting_leaves_the_parents_env_working(reference, tmp_path):
    import json
    import subprocess

    done = subprocess.run([sys.executable, "-c", FORK_SCRIPT], capture_output=True,
                          text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    child, parent = (json.loads(line) for line in done.stdout.splitlines())
    assert "forked child" in child["child_refused"]
    assert parent["child_exit"] == 0
    want = np.array(reference[1:3], dtype=np.float32)
    np.testing.assert_array_equal(np.array(parent["steps"], dtype=np.float32), want)
    np.testing.assert_array_equal(np.array(parent["again"], dtype=np.float32), want)
