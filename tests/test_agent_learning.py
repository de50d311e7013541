"""Learning on a synthetic problem whose best action depends on the music flag.

Three decisions per trial; the states are the same for both moods except the flag. Each
decision costs 0 for the mood's right action (happy: FAST, sad: SLOW), 10 for the other speed
and 20 for BRAKE; r_T = -(10 + total cost). After 96 trials of random exploration (the paper's
phase 1) the aware model must pick the mood's action, the unaware one cannot (its greedy action
is the same under both moods), and both must do better than acting at random (10 per decision).
"""

import numpy as np
import pytest
import torch

from av_agent import Action, AgentConfig, LearnerPair

COST = np.array([[10, 0, 20],   # sad: SLOW best
                 [0, 10, 20]])  # happy: FAST best
BEST = {0: Action.SLOW, 1: Action.FAST}
DECISIONS = 3


def state(i: int, music: int) -> np.ndarray:
    return np.array([-100 + 40 * i, -98 + 40 * i, 10, 10, 5 * i, 0, 0, 0, music], np.float32)


def explore(seed: int, trials: int = 96) -> LearnerPair:
    pair = LearnerPair(AgentConfig(), seed)
    rng = np.random.default_rng(100 + seed)
    for _ in range(trials):
        music = int(rng.integers(2))
        actions = np.array([pair.random_action() for _ in range(DECISIONS)])
        obs = np.stack([state(i, music) for i in range(DECISIONS)])
        pair.add_trial(obs, actions, -(10.0 + COST[music, actions].sum()))
        pair.train()
    return pair


def policy(pair: LearnerPair, model: str) -> np.ndarray:
    """Greedy action per (decision, music)."""
    return np.array([[pair.greedy(state(i, m), model)[0] for m in (0, 1)]
                     for i in range(DECISIONS)])


@pytest.fixture(scope="module")
def pairs() -> list[LearnerPair]:
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return [explore(seed) for seed in range(5)]
    finally:
        torch.set_num_threads(before)


@pytest.mark.slow
def test_aware_model_learns_the_music_dependent_policy(pairs) -> None:
    best = np.array([[BEST[0], BEST[1]]] * DECISIONS)
    accuracy = [np.mean(policy(pair, "aware") == best) for pair in pairs]
    assert np.mean(accuracy) >= 0.85 and min(accuracy) >= 2 / 3, accuracy


@pytest.mark.slow
def test_unaware_model_cannot_and_both_beat_random(pairs) -> None:
    for pair in pairs:
        costs = {}
        for model in ("unaware", "aware"):
            pol = policy(pair, model)
            costs[model] = np.mean([COST[m, pol[i, m]] for i in range(DECISIONS) for m in (0, 1)])
        unaware = policy(pair, "unaware")
        assert np.array_equal(unaware[:, 0], unaware[:, 1])  # blind to the mood...
        assert costs["unaware"] >= 5.0  # ...so it is wrong under one mood at every decision
        assert costs["aware"] < costs["unaware"]
        assert max(costs.values()) < 10.0  # random: (10 + 0 + 20) / 3 per decision
