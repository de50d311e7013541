"""The compiled kernel (av_agent/_kernel.c): the torch path's maths, deterministic in itself,
and guarded against bad input. Its agreement with the plain PyTorch loop over 50 steps of
every target is in tests/test_agent_fast.py."""

import dataclasses

import numpy as np
import pytest
import torch

from av_agent import AgentConfig, AgentError, LearnerPair, compiled
from av_agent.bench import synthetic_trial

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def filled_pair(config: AgentConfig, seed: int = 4) -> LearnerPair:
    pair = LearnerPair(config, seed)
    rng = np.random.default_rng(seed)
    for _ in range(30):
        pair.add_trial(*synthetic_trial(rng))
    return pair


def test_the_kernel_is_built_and_runs_here() -> None:
    # CI installs the project as the README says: the kernel must come with it
    assert compiled.unavailable() is None
    assert AgentConfig().kernel == "compiled"


@pytest.mark.parametrize("model", ["unaware", "aware"])
def test_q_values_match_the_torch_forward_pass(model: str) -> None:
    fast = filled_pair(AgentConfig())
    slow = filled_pair(AgentConfig(kernel="torch"))
    fast.train()
    slow.trainer.flat.copy_(fast.trainer.flat)
    obs = np.random.default_rng(1).uniform(0, 100, (40, 9)).astype(np.float32)
    obs[:, 8] = np.arange(40) % 2
    q, reference = fast.q_values(obs, model), slow.q_values(obs, model)
    assert q.shape == (40, 3) and q.dtype == np.float32
    np.testing.assert_allclose(q, reference, rtol=1e-5, atol=1e-5)
    assert fast.q_values(obs[0], model).shape == (3,)
    if model == "unaware":  # the unaware model never reads the music
        flipped = obs.copy()
        flipped[:, 8] = 1 - flipped[:, 8]
        assert np.array_equal(fast.q_values(flipped, model), q)


@pytest.mark.parametrize("target", ["q", "mc", "td"])
def test_the_same_seed_gives_the_same_bits(target: str) -> None:
    config = AgentConfig(target=target, iterations=30, target_sync=7)
    a, b = filled_pair(config), filled_pair(config)
    for _ in range(3):
        a.train()
        b.train()
    assert torch.equal(a.trainer.flat, b.trainer.flat)
    assert torch.equal(a.target_flat, b.target_flat)
    assert torch.equal(a.trainer.exp_avg_sq, b.trainer.exp_avg_sq)
    assert torch.equal(a.last_loss, b.last_loss) and bool(torch.isfinite(a.last_loss).all())


def test_the_unaware_music_weights_stay_exactly_zero() -> None:
    pair = filled_pair(AgentConfig(iterations=200))
    for _ in range(3):
        pair.train()
    assert torch.count_nonzero(pair.params.w1[0, 8]) == 0
    assert torch.count_nonzero(pair.params.w1[1, 8]) > 0


def test_a_wider_network_runs_on_the_generic_width() -> None:
    # 32 units take a copy specialised for 4 registers; 48 the generic loop
    for hidden in (8, 48):
        fast = filled_pair(AgentConfig(hidden=hidden, iterations=20))
        slow = filled_pair(AgentConfig(hidden=hidden, iterations=20, kernel="torch"))
        batch = fast.memory.gather(fast.memory.sample(np.random.default_rng(2), 20))
        fast.fit(batch)
        slow.fit(batch)
        torch.testing.assert_close(fast.trainer.flat, slow.trainer.flat, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("hidden", [20, 136])
def test_a_width_the_kernel_cannot_hold_is_refused_by_name(hidden: int) -> None:
    with pytest.raises(AgentError, match=f"kernel 'compiled' needs 'hidden' a multiple of 8 "
                                         f"up to 128 \\(got {hidden}\\)"):
        AgentConfig(hidden=hidden)
    AgentConfig(hidden=hidden, kernel="torch")  # the torch path takes any width


def test_an_unknown_kernel_is_refused() -> None:
    with pytest.raises(AgentError, match="unknown kernel 'cuda'; available: compiled, torch"):
        AgentConfig(kernel="cuda")


def test_the_kernel_checks_its_buffers_instead_of_overrunning_them() -> None:
    pair = filled_pair(AgentConfig())
    batch = pair.memory.gather(pair.memory.sample(pair.replay_rng, 5))
    flat = pair.trainer.flat.numpy()
    kwargs = dict(hidden=32, iterations=1, steps=0, target_sync=1, mode="q", gamma=0.9,
                  learning_rate=1e-3)
    args = [flat, pair.trainer.exp_avg.numpy(), pair.trainer.exp_avg_sq.numpy(),
            pair.target_flat.numpy(), batch.obs, batch.next_obs, batch.actions,
            batch.mc_targets, batch.dones]
    short = list(args)
    short[5] = batch.next_obs[:-1]
    with pytest.raises(ValueError, match="next_x"):
        compiled.fit(*short, **kwargs)
    bad = list(args)
    bad[6] = np.full_like(batch.actions, 3)
    with pytest.raises(ValueError, match="action 3 at row 0"):
        compiled.fit(*bad, **kwargs)
    with pytest.raises(ValueError, match="flat"):
        compiled.fit(*args, **{**kwargs, "hidden": 16})


def test_a_checkpoint_from_before_the_kernel_resumes_on_the_torch_path(tmp_path) -> None:
    pair = filled_pair(AgentConfig(kernel="torch"))
    pair.train()
    path = tmp_path / "agent.pt"
    pair.save(path)
    raw = torch.load(path, weights_only=False)
    del raw["config"]["kernel"]  # as a checkpoint of moodcross before the kernel
    torch.save(raw, path)
    loaded = LearnerPair.load(path)
    assert loaded.config == dataclasses.replace(pair.config, kernel="torch")
    assert torch.equal(loaded.trainer.flat, pair.trainer.flat)


def test_a_study_whose_kernel_cannot_run_fails_before_any_worker(monkeypatch) -> None:
    from moodcross.config import RunSettings, StudyConfig
    from moodcross.errors import MoodcrossError
    from moodcross.run_input import check_study

    monkeypatch.setattr(compiled, "_module", lambda: "this CPU lacks AVX2 or FMA")
    with pytest.raises(MoodcrossError, match='agent.kernel = "compiled": this CPU lacks AVX2 '
                                             'or FMA; or set agent.kernel = "torch"'):
        check_study(StudyConfig(participants=1), RunSettings())
    torch_config = StudyConfig(participants=1)
    torch_config = dataclasses.replace(
        torch_config, agent=dataclasses.replace(torch_config.agent, kernel="torch"))
    check_study(torch_config, RunSettings())  # the torch path needs no kernel
