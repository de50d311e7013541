"""The fast stacked trainer trains exactly like two nn.Sequential nets + torch.optim.Adam."""

import numpy as np
import pytest
import torch

from av_agent import AgentConfig, LearnerPair
from av_agent.bench import synthetic_trial
from av_agent.fast import StackedTrainer
from av_agent.network import state_dict
from av_agent.reference import PlainLearner, PlainPair

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def replay_batch(seed: int, shared_init: bool = True):
    pair = LearnerPair(AgentConfig(shared_init=shared_init), seed)
    rng = np.random.default_rng(seed)
    for _ in range(30):
        pair.add_trial(*synthetic_trial(rng))
    return pair, pair.memory.gather(pair.memory.sample(pair.replay_rng, 20))


def max_difference(a: dict, b: dict) -> float:
    assert sorted(a) == sorted(b)
    return max((a[k] - b[k]).abs().max().item() for k in a)


@pytest.mark.parametrize("fused", [True, False], ids=["fused-adam", "composite-adam"])
@pytest.mark.parametrize("shared_init", [True, False])
def test_fast_path_equals_plain_reference_after_50_steps(fused: bool, shared_init: bool) -> None:
    pair, batch = replay_batch(3, shared_init)
    fast = StackedTrainer(pair.trainer.flat.clone(), 32, 1e-3, fused=fused)
    fast.load(batch.obs, batch.actions)
    fast.set_targets(torch.from_numpy(batch.mc_targets))
    plain = PlainPair(pair.params, 1e-3)
    plain.load(batch.obs, batch.actions, batch.mc_targets)
    start = plain.state_dict()
    assert max_difference(state_dict(fast.p), start) == 0.0  # the same initialisation
    for _ in range(50):
        fast.step()
        plain.step()
    assert max_difference(state_dict(fast.p), start) > 1e-3  # it did train...
    assert max_difference(state_dict(fast.p), plain.state_dict()) < 1e-5  # ...identically
    # The reported loss is the MSE of the last forward pass, per model.
    with torch.no_grad():
        x, a = torch.from_numpy(batch.obs), torch.from_numpy(batch.actions)[:, None]
        losses = []
        for k, net in enumerate(plain.nets):
            q = net(x[:, :8] if k == 0 else x).gather(1, a).squeeze(1)
            losses.append(((q - torch.from_numpy(batch.mc_targets)) ** 2).mean())
    fast.step()  # last_loss reports the forward pass of the latest step
    torch.testing.assert_close(fast.last_loss(), torch.stack(losses), rtol=1e-4, atol=1e-4)


def test_per_model_targets_match_the_reference() -> None:
    pair, batch = replay_batch(5)
    targets = np.stack([batch.mc_targets, batch.mc_targets * 0.5 - 3.0])
    fast = StackedTrainer(pair.trainer.flat.clone(), 32, 1e-3)
    fast.load(batch.obs, batch.actions)
    fast.set_targets(torch.from_numpy(targets))
    plain = PlainPair(pair.params, 1e-3)
    plain.load(batch.obs, batch.actions, targets)
    for _ in range(50):
        fast.step()
        plain.step()
    assert max_difference(state_dict(fast.p), plain.state_dict()) < 1e-5


def test_unaware_music_weights_stay_exactly_zero() -> None:
    pair, batch = replay_batch(7)
    assert batch.obs[:, 8].min() != batch.obs[:, 8].max()  # both moods in the batch
    fast = pair.trainer
    fast.load(batch.obs, batch.actions)
    fast.set_targets(torch.from_numpy(batch.mc_targets))
    for _ in range(200):
        fast.step()
    assert torch.count_nonzero(fast.p.w1[0, 8]) == 0
    assert torch.count_nonzero(fast.p.w1[1, 8]) > 0  # the aware model did learn from it


def test_flushing_tiny_adam_moments_changes_no_weight() -> None:
    rng = np.random.default_rng(0)
    obs, actions = rng.random((40, 9)).astype(np.float32), rng.integers(0, 3, 40)
    targets = torch.from_numpy(-30.0 * rng.random(40).astype(np.float32))
    pair = LearnerPair(AgentConfig(), 0)
    runs = []
    for flush in (True, False):
        fast = StackedTrainer(pair.trainer.flat.clone(), 32, 1e-3)
        fast.flush = flush
        fast.load(obs, actions)
        fast.set_targets(targets)
        for _ in range(1500):
            fast.step()
        denormal = (fast.exp_avg != 0) & (fast.exp_avg.abs() < torch.finfo(torch.float32).tiny)
        runs.append((fast.flat.clone(), int(denormal.sum())))
    (flushed, n_flushed), (kept, n_kept) = runs
    assert n_flushed == 0 and n_kept > 0  # the unflushed run really had denormal moments
    assert torch.equal(flushed, kept)


@pytest.mark.parametrize("kernel", ["compiled", "torch"])
@pytest.mark.parametrize("target", ["q", "td", "mc"])
def test_fit_equals_the_plain_learner_after_50_steps(target: str, kernel: str) -> None:
    # Target-network copies every 20 steps, so the 50 steps span three of them.
    config = AgentConfig(target=target, iterations=25, target_sync=20, gamma=0.9,
                         kernel=kernel)
    pair = LearnerPair(config, 9)
    rng = np.random.default_rng(9)
    for _ in range(30):
        pair.add_trial(*synthetic_trial(rng))
    plain = PlainLearner(pair.params, config)
    start = plain.pair.state_dict()
    for _ in range(2):
        batch = pair.memory.gather(pair.memory.sample(pair.replay_rng, 20))
        pair.fit(batch)
        plain.fit(batch)
    assert pair.steps == plain.steps == 50
    assert max_difference(pair.state_dict(), start) > 1e-3
    assert max_difference(pair.state_dict(), plain.pair.state_dict()) < 1e-5
