"""CrossingEnv in the standard RL workflows, several envs in one process: gymnasium's
check_env on gym.make, SB3 with an EvalCallback, DummyVecEnv, the sync vector env, and the
simulation freed after a failure, a close or garbage collection."""

from __future__ import annotations

import gc
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sumo_net
from sumo_net.env import CrossingEnv
from sumo_net.errors import NetworkError
from sumo_net.world import open_world

pytestmark = pytest.mark.usefixtures("no_world_left_open")


@pytest.fixture(autouse=True)
def headless(monkeypatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")


@pytest.mark.parametrize(("aware", "simulation"),
                         [(True, "auto"), (False, "auto"), (True, "worker")])
def test_gymnasium_check_env_on_gym_make_with_the_render_check(aware, simulation) -> None:
    """check_env re-makes the env for every render mode while the first is open."""
    env = gym.make(sumo_net.ENV_ID, music_aware=aware, simulation=simulation)
    assert env.unwrapped.simulation == ("local" if simulation == "auto" else "worker")
    assert env.observation_space.shape == ((9,) if aware else (8,))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_stable_baselines3_env_checker_passes() -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(sumo_net.ENV_ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["PPO", "DQN"])
def test_sb3_learns_with_an_eval_callback_on_a_second_env(algo: str, tmp_path) -> None:
    import stable_baselines3
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(sumo_net.ENV_ID)
    eval_env = Monitor(gym.make(sumo_net.ENV_ID))
    assert eval_env.unwrapped.simulation == "worker"
    kwargs = {"PPO": {"n_steps": 64, "batch_size": 32, "n_epochs": 2},
              "DQN": {"learning_starts": 50, "train_freq": 4, "buffer_size": 1000}}[algo]
    model = getattr(stable_baselines3, algo)("MlpPolicy", env, seed=0, verbose=0,
                                             policy_kwargs={"net_arch": [32, 32]}, **kwargs)
    callback = EvalCallback(eval_env, eval_freq=100, n_eval_episodes=2,
                            log_path=str(tmp_path), best_model_save_path=str(tmp_path))
    model.learn(total_timesteps=300, callback=callback)
    assert len(callback.evaluations_results) == 3
    assert all(-400 < r < 0 for rs in callback.evaluations_results for r in rs)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(int(action))
    env.close()
    eval_env.close()


ACTIONS = [[0, 2, 1], [1, 1, 0], [2, 0, 0], [0, 0, 2], [1, 2, 1], [2, 2, 0]]


def single_runs(seeds: list[int]) -> list[list[np.ndarray]]:
    """Each env alone, one after the other: the observations of its first episode."""
    out = []
    for i, seed in enumerate(seeds):
        env = CrossingEnv()
        obs, _ = env.reset(seed=seed)
        trace = [obs]
        for k in range(40):
            obs, _, terminated, _, _ = env.step(ACTIONS[k % len(ACTIONS)][i])
            trace.append(obs)
            if terminated:
                break
        env.close()
        out.append(trace)
    return out


def vector_runs(envs, seeds: list[int]) -> list[list[np.ndarray]]:
    """The same episodes through a vector env (autoreset ignored after each one's end)."""
    traces: list[list[np.ndarray]] = [[] for _ in seeds]
    done = [False] * len(seeds)
    obs = envs.reset(seed=seeds) if not hasattr(envs, "seed") else None
    if obs is None:  # SB3's VecEnv: seed each env's first episode itself
        obs = np.stack([envs.env_method("reset", seed=s, indices=i)[0][0]
                        for i, s in enumerate(seeds)])
    else:
        obs = obs[0]
    for i in range(len(seeds)):
        traces[i].append(obs[i])
    for k in range(40):
        result = envs.step(np.array(ACTIONS[k % len(ACTIONS)]))
        obs, ends = result[0], (result[2] if len(result) == 4 else result[2] | result[3])
        infos = result[-1]
        for i in range(len(seeds)):
            if done[i]:
                continue
            if ends[i]:
                final = infos[i]["terminal_observation"] if isinstance(infos, list) else \
                    infos["final_obs"][i]
                traces[i].append(final)
                done[i] = True
            else:
                traces[i].append(obs[i])
        if all(done):
            return traces
    raise AssertionError("episodes did not end")


SEEDS = [21, 22, 23]


def test_sync_vector_env_with_three_envs_equals_three_single_envs() -> None:
    envs = gym.make_vec(sumo_net.ENV_ID, num_envs=3, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP})
    got = vector_runs(envs, SEEDS)
    envs.close()
    want = single_runs(SEEDS)
    for g, w in zip(got, want, strict=True):
        assert len(g) == len(w) and all(np.array_equal(a, b) for a, b in zip(g, w, strict=True))


def test_dummy_vec_env_with_three_envs_equals_three_single_envs() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    envs = DummyVecEnv([lambda: gym.make(sumo_net.ENV_ID) for _ in SEEDS])
    got = vector_runs(envs, SEEDS)
    envs.close()
    want = single_runs(SEEDS)
    for g, w in zip(got, want, strict=True):
        assert len(g) == len(w) and all(np.array_equal(a, b) for a, b in zip(g, w, strict=True))


def test_async_vector_env_runs() -> None:
    envs = gym.make_vec(sumo_net.ENV_ID, num_envs=2, vectorization_mode="async")
    obs, _ = envs.reset(seed=3)
    assert obs.shape == (2, 9)
    for _ in range(6):
        obs, *_ = envs.step(envs.action_space.sample())
    assert obs.shape == (2, 9)
    envs.close()


def test_a_failed_construction_leaves_nothing_open() -> None:
    with pytest.raises(Exception, match="unknown driver"):
        gym.make(sumo_net.ENV_ID, driver="no-such-driver")
    with pytest.raises(Exception, match="unknown driver"):
        gym.make(sumo_net.ENV_ID, driver="no-such-driver", simulation="worker")
    assert open_world() is None
    env = gym.make(sumo_net.ENV_ID)
    assert env.unwrapped.simulation == "local"
    env.reset(seed=0)
    env.close()


def test_an_env_dropped_without_close_frees_its_simulation() -> None:
    env = gym.make(sumo_net.ENV_ID)
    env.reset(seed=0)
    worker = gym.make(sumo_net.ENV_ID)
    proc = worker.unwrapped._trial._proc
    assert open_world() is not None and proc.poll() is None
    del env, worker
    gc.collect()
    assert open_world() is None
    assert proc.wait(timeout=10) == 0
    again = CrossingEnv(simulation="local")
    again.reset(seed=0)
    again.close()


def test_local_refuses_a_second_simulation_in_this_process() -> None:
    first = CrossingEnv()
    with pytest.raises(NetworkError, match="simulation='auto' or 'worker'"):
        CrossingEnv(simulation="local")
    with pytest.raises(NetworkError, match="simulation must be one of auto, local, worker"):
        CrossingEnv(simulation="remote")
    first.close()


@pytest.mark.parametrize("bad", [{"driver_params": {"no_such_param": 1}, "driver_seed": 1},
                                 {"network": "no-such-network"}])
def test_worker_errors_arrive_as_the_same_type_and_message(bad) -> None:
    with pytest.raises(Exception) as local:
        CrossingEnv(simulation="local", **bad)
    with pytest.raises(Exception) as worker:
        CrossingEnv(simulation="worker", **bad)
    assert type(worker.value) is type(local.value)
    assert str(worker.value) == str(local.value)
    assert open_world() is None


def test_a_worker_that_dies_gives_one_clear_error() -> None:
    first = CrossingEnv()
    env = CrossingEnv()
    env.reset(seed=0)
    env._trial._proc.kill()
    with pytest.raises(NetworkError, match=r"the env's worker process died \(exit code -9\)"):
        env.step(0)
    env.close()
    first.close()


def test_sumo_refusing_the_network_leaves_nothing_open(tmp_path) -> None:
    """A failure inside SUMO's start, in-process and in a worker: the same error, nothing
    left open, and the next gym.make gets the in-process simulation."""
    from sumo_net.spec import load_network

    crossing = load_network()
    net = tmp_path / "crossing.net.xml"
    net.write_text(crossing.net_file.read_text())
    spec = load_network(net, av_route=["W2C", "C2E"], human_route=["S2C", "C2N"])
    net.write_text(crossing.net_file.read_text()[:3000])  # broken after validation
    errors = []
    for simulation in ("local", "worker"):
        with pytest.raises(NetworkError, match="SUMO refused the network: .+") as info:
            gym.make(sumo_net.ENV_ID, network=spec, simulation=simulation)
        errors.append(str(info.value))
    assert errors[0] == errors[1] and open_world() is None
    env = gym.make(sumo_net.ENV_ID)
    assert env.unwrapped.simulation == "local"
    env.close()
