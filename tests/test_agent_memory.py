"""Whole-trial memory: uniform sampling with replacement, exact batches, input checks."""

import numpy as np
import pytest

from av_agent import AgentError, TrialMemory, mc_targets

SCALE = (160.0, 160.0, 16.0, 16.0, 60.0, 1.0, 1.0, 1.0, 1.0)


def trial(j: int, length: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Trial j: every value encodes (trial, decision) so rows can be traced back."""
    obs = np.zeros((length, 9), np.float32)
    obs[:, 0] = 160.0 * j
    obs[:, 4] = 60.0 * np.arange(length)
    obs[:, 8] = j % 2
    return obs, np.arange(length) % 3, -10.0 - j


def filled(n: int) -> TrialMemory:
    memory = TrialMemory(SCALE, 0.9, capacity=4)  # tiny capacity: growth is exercised too
    for j in range(n):
        memory.add(*trial(j, 1 + j % 5))
    return memory


def test_sampling_is_uniform_with_replacement() -> None:
    memory, rng = filled(10), np.random.default_rng(1234)
    draws = np.concatenate([memory.sample(rng, 20) for _ in range(1000)])
    counts = np.bincount(draws, minlength=10)
    chi2 = ((counts - 2000.0) ** 2 / 2000.0).sum()
    assert chi2 < 27.88  # chi-square, 9 degrees of freedom, p = 0.001
    # With replacement: 20 draws from 10 trials always repeat; from one trial, all the same.
    assert all(len(set(memory.sample(rng, 20))) < 20 for _ in range(50))
    assert set(filled(1).sample(rng, 20)) == {0}
    # Uniform over ALL trials so far, the newest included.
    memory.add(*trial(10, 2))
    assert 10 in memory.sample(rng, 500)


def test_batch_holds_exactly_the_sampled_trials_in_draw_order() -> None:
    memory = filled(7)
    trials = np.array([3, 0, 3, 6])
    batch = memory.gather(trials)
    expect = [trial(j, 1 + j % 5) for j in trials]
    np.testing.assert_array_equal(batch.trials, trials)
    np.testing.assert_allclose(batch.obs, np.concatenate([o for o, _, _ in expect]) / SCALE,
                               rtol=1e-6)
    np.testing.assert_array_equal(batch.actions, np.concatenate([a for _, a, _ in expect]))
    np.testing.assert_allclose(batch.mc_targets,
                               np.concatenate([mc_targets(len(a), r, 0.9) for _, a, r in expect]))
    ends = np.cumsum([len(a) for _, a, _ in expect]) - 1
    np.testing.assert_array_equal(np.flatnonzero(batch.dones), ends)
    np.testing.assert_array_equal(batch.rewards[ends], [r for _, _, r in expect])
    assert np.count_nonzero(batch.rewards) == len(trials)
    # s_{i+1} is the next decision of the same trial; at the end the row itself.
    np.testing.assert_array_equal(batch.next_obs[~batch.dones], batch.obs[1:][~batch.dones[:-1]])
    np.testing.assert_array_equal(batch.next_obs[batch.dones], batch.obs[batch.dones])
    assert batch.obs.dtype == np.float32 and batch.obs.flags.c_contiguous


def test_rows_are_normalised_by_the_fixed_scale() -> None:
    memory = TrialMemory(SCALE, 0.9)
    memory.add(np.array([[80.0, -160.0, 8.0, 16.0, 30.0, 1, 0, 1, 1]]), np.array([2]), -5.0)
    np.testing.assert_allclose(memory.trial(0).obs, [[0.5, -1.0, 0.5, 1.0, 0.5, 1, 0, 1, 1]])


def test_state_round_trip() -> None:
    memory, copy = filled(9), TrialMemory(SCALE, 0.9)
    copy.load_state(memory.state())
    assert len(copy) == 9 and copy.n_transitions == memory.n_transitions
    everything = np.arange(9)
    for field_a, field_b in zip(memory.gather(everything), copy.gather(everything), strict=True):
        np.testing.assert_array_equal(field_a, field_b)


@pytest.mark.parametrize("obs, actions, reward, message", [
    (np.zeros((2, 8)), np.zeros(2, int), -1.0, r"shape \(T, 9\)"),
    (np.zeros((0, 9)), np.zeros(0, int), -1.0, r"T >= 1"),
    (np.full((1, 9), np.nan), np.zeros(1, int), -1.0, "finite"),
    (np.zeros((2, 9)), np.zeros(3, int), -1.0, r"'actions' must have shape \(2,\)"),
    (np.zeros((2, 9)), np.array([0, 3]), -1.0, r"integers in 0..2"),
    (np.zeros((2, 9)), np.array([0.0, 1.0]), -1.0, r"integers in 0..2"),
    (np.zeros((2, 9)), np.zeros(2, int), float("inf"), "'reward' must be finite"),
])
def test_bad_trials_are_refused(obs, actions, reward, message) -> None:
    with pytest.raises(AgentError, match=message):
        TrialMemory(SCALE, 0.9).add(obs, actions, reward)


def test_sampling_an_empty_memory_is_an_error() -> None:
    with pytest.raises(AgentError, match="empty memory"):
        TrialMemory(SCALE, 0.9).sample(np.random.default_rng(0), 20)
