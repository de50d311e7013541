"""Speed benchmark of the learner (``scripts/bench_agent.py`` is a thin wrapper around main).

(a) microseconds per network gradient step of ``LearnerPair.fit`` with the default compiled
kernel and with the torch path (``kernel = "torch"``; for the bootstrapping targets both
include the target network's copies and targets), (b) the same for the plain reference
(``PlainLearner``) from the same weights on the same batch, measured in alternating rounds so
machine noise hits all alike, (c) the ratios to the plain loop, which transfer between
machines, (d) the wall time of one participant's complete training: 192 trials of 3-5
decisions, each followed by ``train()`` (100 iterations x 2 models on ~60-120 rows). A
"network step" is one model's gradient step, so one iteration of the pair counts as two.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from collections.abc import Sequence

import numpy as np
import torch

from av_agent.config import DEFAULT_OBS_SCALE, N_ACTIONS, TARGETS, AgentConfig
from av_agent.learner import LearnerPair
from av_agent.reference import PlainLearner

TRIALS_PER_PARTICIPANT = 192


def synthetic_trial(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    """A made-up trial shaped like the crossing's: 3-5 decisions, r_T = -t - 100 * crashed."""
    t_len = int(rng.integers(3, 6))
    elapsed = np.sort(rng.uniform(0.0, 20.0, t_len))
    elapsed[0] = 0.0
    obs = np.zeros((t_len, 9), np.float32)
    obs[:, 0] = -100.0 + 7.0 * elapsed + rng.normal(0.0, 3.0, t_len)
    obs[:, 1] = -98.0 + 6.0 * elapsed + rng.normal(0.0, 3.0, t_len)
    obs[:, 2] = rng.uniform(0.0, 14.0, t_len)
    obs[:, 3] = rng.uniform(0.0, 14.0, t_len)
    obs[:, 4] = elapsed
    obs[:, 8] = float(rng.integers(2))
    crashed = rng.random() < 0.1
    reward = -float(rng.uniform(10.0, 25.0)) - 100.0 * crashed
    return obs, rng.integers(0, N_ACTIONS, t_len), reward


def step_times(rounds: int, fits: int, target: str = "q",
               seed: int = 0) -> dict[str, float]:
    """Median us per network step of whole ``fit`` calls (100 iterations) on one replay batch
    of a 96-trial memory: {"compiled", "torch", "plain"}."""
    config = AgentConfig(target=target)
    pair = LearnerPair(config, seed)
    rng = np.random.default_rng(seed)
    for _ in range(96):
        pair.add_trial(*synthetic_trial(rng))
    batch = pair.memory.gather(pair.memory.sample(pair.replay_rng, config.replay_trials))
    torch_pair = LearnerPair(dataclasses.replace(config, kernel="torch"), seed)
    plain = PlainLearner(pair.params, config)
    fits_of = {"compiled": (pair.fit, fits), "torch": (torch_pair.fit, max(1, fits // 4)),
               "plain": (plain.fit, max(1, fits // 8))}
    times: dict[str, list[float]] = {name: [] for name in fits_of}
    per_fit = config.iterations * 2  # 2 networks per iteration
    for _ in range(rounds):
        for name, (fit, n) in fits_of.items():
            start = time.perf_counter()
            for _ in range(n):
                fit(batch)
            times[name].append((time.perf_counter() - start) / n / per_fit * 1e6)
    return {name: statistics.median(t) for name, t in times.items()}


def participant_seconds(seed: int = 0, trials: int = TRIALS_PER_PARTICIPANT,
                        target: str = "q") -> float:
    """Wall time of add_trial + train() for ``trials`` synthetic trials from a fresh pair."""
    rng = np.random.default_rng(seed)
    data = [synthetic_trial(rng) for _ in range(trials)]
    start = time.perf_counter()
    pair = LearnerPair(AgentConfig(obs_scale=DEFAULT_OBS_SCALE, target=target), seed)
    for obs, actions, reward in data:
        pair.add_trial(obs, actions, reward)
        pair.train()
    return time.perf_counter() - start


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer timing rounds (~3 s)")
    parser.add_argument("--target", choices=TARGETS, default="q",
                        help="regression target to time (default: q, the study's)")
    args = parser.parse_args(argv)
    # A benchmark process of its own: the figures are defined on one torch thread.
    torch.set_num_threads(1)
    rounds, fits = (3, 4) if args.quick else (9, 20)
    us = step_times(rounds, fits, args.target)
    fast_us, torch_us, plain_us = us["compiled"], us["torch"], us["plain"]
    train_s = participant_seconds(target=args.target)
    result = {"target": args.target, "us_per_step": round(fast_us, 2),
              "torch_us_per_step": round(torch_us, 2), "plain_us_per_step": round(plain_us, 2),
              "speedup": round(plain_us / fast_us, 2),
              "torch_speedup": round(plain_us / torch_us, 2),
              "compiled_over_torch": round(torch_us / fast_us, 2),
              "participant_train_s": round(train_s, 3)}
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, target "
          f"{args.target}{', quick run' if args.quick else ''}")
    print(f"(a) compiled kernel:  {fast_us:8.2f} us per network gradient step (the default)")
    print(f"    torch path:       {torch_us:8.2f} us per network gradient step")
    print(f"(b) plain reference:  {plain_us:8.2f} us per network gradient step")
    print(f"(c) speed-up:         {plain_us / fast_us:8.2f} x compiled, "
          f"{plain_us / torch_us:.2f} x torch, compiled/torch {torch_us / fast_us:.2f} x")
    print(f"(d) one participant:  {train_s:8.3f} s ({TRIALS_PER_PARTICIPANT} trials x "
          f"{AgentConfig().iterations} iterations x 2 models, compiled)")
    print(json.dumps(result))
    return result
