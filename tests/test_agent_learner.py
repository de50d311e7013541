"""LearnerPair: initialisation, acting, TD training, determinism, checkpoints."""

import copy

import numpy as np
import pytest
import torch

from av_agent import AgentConfig, AgentError, LearnerPair, td_targets
from av_agent.bench import synthetic_trial
from av_agent.reference import PlainPair

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def run(pair: LearnerPair, trials: int, data_seed: int = 0) -> None:
    """Explore like phase 1: the pair's own random actions, train after every trial."""
    rng = np.random.default_rng(data_seed)
    for _ in range(trials):
        obs, _, reward = synthetic_trial(rng)
        actions = np.array([pair.random_action() for _ in obs])
        pair.add_trial(obs, actions, reward)
        pair.train()


def test_shared_init_makes_the_models_differ_only_in_the_music_weight() -> None:
    sd = LearnerPair(AgentConfig(), 0).state_dict()
    torch.testing.assert_close(sd["aware.0.weight"][:, :8], sd["unaware.0.weight"], rtol=0, atol=0)
    assert torch.count_nonzero(sd["aware.0.weight"][:, 8]) == 0
    for key in ("0.bias", "2.weight", "2.bias", "4.weight", "4.bias"):
        assert torch.equal(sd[f"aware.{key}"], sd[f"unaware.{key}"])
    assert sd["unaware.0.weight"].shape == (32, 8) and sd["aware.0.weight"].shape == (32, 9)
    # nn.Linear's default range, U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
    assert sd["unaware.2.weight"].abs().max() <= 32 ** -0.5
    independent = LearnerPair(AgentConfig(shared_init=False), 0).state_dict()
    assert not torch.equal(independent["aware.2.weight"], independent["unaware.2.weight"])
    assert torch.count_nonzero(independent["aware.0.weight"][:, 8]) == 32


def test_acting() -> None:
    pair = LearnerPair(AgentConfig(), 1)
    actions = [pair.random_action() for _ in range(3000)]
    assert np.abs(np.bincount(actions, minlength=3) / 3000 - 1 / 3).max() < 0.03
    obs = synthetic_trial(np.random.default_rng(0))[0]
    q = pair.q_values(obs[0], "aware")
    assert q.shape == (3,) and q.dtype == np.float32
    action, q2 = pair.greedy(obs[0], "aware")
    assert action == int(np.argmax(q)) and np.array_equal(q, q2)
    batch_q = pair.q_values(obs, "unaware")
    np.testing.assert_allclose(batch_q[0], pair.q_values(obs[0], "unaware"), rtol=1e-6)
    # The unaware model cannot see the music flag; the (shared-init) aware one starts blind too.
    flipped = obs[0].copy()
    flipped[8] = 1.0 - flipped[8]
    assert np.array_equal(pair.q_values(flipped, "unaware"), pair.q_values(obs[0], "unaware"))
    with pytest.raises(AgentError, match="unknown model 'blind'; available: unaware, aware"):
        pair.q_values(obs[0], "blind")
    with pytest.raises(AgentError, match=r"shape \(9,\)"):
        pair.q_values(obs[0, :8], "aware")


def test_a_standalone_network_gives_the_pairs_q_values() -> None:
    pair = LearnerPair(AgentConfig(), 2)
    run(pair, 5)
    obs = synthetic_trial(np.random.default_rng(9))[0]
    x = torch.from_numpy(obs / np.asarray(pair.config.obs_scale, np.float32))
    with torch.no_grad():
        np.testing.assert_allclose(pair.network("unaware")(x[:, :8]).numpy(),
                                   pair.q_values(obs, "unaware"), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(pair.network("aware")(x).numpy(),
                                   pair.q_values(obs, "aware"), rtol=1e-5, atol=1e-5)


@pytest.fixture
def float64():
    """Parity in float64: in float32 the stacked bmm and the per-model matmul round their sums
    differently (~1e-7), and 140 Adam steps with target syncs amplify that to ~1e-2 on some
    CPUs (AVX2 without AVX-512), so a float32 comparison would test the machine, not the maths.
    """
    before = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(before)


def test_the_compiled_kernel_refuses_another_default_dtype(float64) -> None:
    with pytest.raises(AgentError, match="kernel 'compiled' computes in float32"):
        LearnerPair(AgentConfig(), 0)


def test_td_training_follows_the_plain_loop_with_a_synced_target_network(float64) -> None:
    # the torch path: it follows torch's default dtype; the compiled kernel is float32 only
    cfg = AgentConfig(target="td", iterations=70, target_sync=30, gamma=0.8, kernel="torch")
    pair = LearnerPair(cfg, 4)
    assert pair.trainer.flat.dtype == torch.float64
    rng = np.random.default_rng(4)
    for _ in range(12):
        pair.add_trial(*synthetic_trial(rng))
    plain = PlainPair(pair.params, cfg.learning_rate)
    target_nets = None
    step = 0
    for _ in range(2):  # two training calls: the sync schedule runs across them
        pair.train()
        batch = pair.last_batch
        x_next = torch.from_numpy(batch.next_obs).double()
        for i in range(cfg.iterations):
            if step % cfg.target_sync == 0:
                target_nets = copy.deepcopy(plain.nets)
            if step % cfg.target_sync == 0 or i == 0:
                with torch.no_grad():
                    next_q = torch.stack([target_nets[0](x_next[:, :8]), target_nets[1](x_next)])
                y = td_targets(torch.from_numpy(batch.rewards), torch.from_numpy(batch.dones),
                               next_q, cfg.gamma)
                plain.load(batch.obs, batch.actions, y.numpy())
            plain.step()
            step += 1
    assert pair.steps == step == 140
    got, want = pair.state_dict(), plain.state_dict()
    assert max((got[k] - want[k]).abs().max().item() for k in got) < 1e-9


@pytest.mark.parametrize("target", ["mc", "td"])
def test_same_seed_same_weights_bit_for_bit(target: str) -> None:
    pairs = [LearnerPair(AgentConfig(target=target), seed) for seed in (11, 11, 12)]
    for pair in pairs:
        run(pair, 6)
    same, other = pairs[0].state_dict(), pairs[2].state_dict()
    assert all(torch.equal(same[k], pairs[1].state_dict()[k]) for k in same)
    assert not any(torch.equal(same[k], other[k]) for k in same)


@pytest.mark.parametrize("target", ["mc", "td"])
def test_checkpoint_round_trip_continues_identically(tmp_path, target: str) -> None:
    cfg = AgentConfig(target=target, target_sync=40, obs_scale=(100.0,) * 4 + (50.0,) + (1.0,) * 4)
    pair = LearnerPair(cfg, 21)
    run(pair, 5)
    pair.save(tmp_path / "pair.pt")
    loaded = LearnerPair.load(tmp_path / "pair.pt")
    assert loaded.config == cfg and loaded.steps == pair.steps and len(loaded.memory) == 5
    obs = synthetic_trial(np.random.default_rng(3))[0]
    for model in ("unaware", "aware"):
        assert np.array_equal(loaded.q_values(obs, model), pair.q_values(obs, model))
    run(pair, 4, data_seed=1)
    run(loaded, 4, data_seed=1)
    a, b = pair.state_dict(), loaded.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert pair.random_action() == loaded.random_action()


def test_loading_something_else_is_an_agent_error(tmp_path) -> None:
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(AgentError, match="not a LearnerPair checkpoint"):
        LearnerPair.load(tmp_path / "other.pt")
    with pytest.raises(AgentError, match="no checkpoint at"):
        LearnerPair.load(tmp_path / "missing.pt")


def test_bad_constructor_arguments() -> None:
    with pytest.raises(AgentError, match="'seed' must be an integer >= 0"):
        LearnerPair(AgentConfig(), -1)
    with pytest.raises(AgentError, match="'config' must be an AgentConfig"):
        LearnerPair({"gamma": 0.9}, 0)  # type: ignore[arg-type]
    with pytest.raises(AgentError, match="empty memory"):
        LearnerPair(AgentConfig(), 0).train()


def _tampered(path, change) -> None:
    raw = torch.load(path, weights_only=True)
    change(raw)
    torch.save(raw, path)


@pytest.mark.parametrize(("write", "words"), [
    (lambda p: p.write_bytes(b"\x00\xff garbage, not a torch file"), "not a readable checkpoint"),
    (lambda p: p.write_bytes(b""), "not a readable checkpoint"),
    (lambda p: _tampered(p, lambda raw: raw.update(flat=torch.zeros(3))), "damaged checkpoint"),
    (lambda p: _tampered(p, lambda raw: raw["memory"].clear()), "damaged checkpoint"),
    (lambda p: _tampered(p, lambda raw: raw.pop("steps")), "damaged checkpoint"),
    (lambda p: _tampered(p, lambda raw: raw.update(config={"gamma": 7})), "damaged checkpoint"),
])
def test_a_garbage_or_tampered_checkpoint_names_the_file(tmp_path, write, words) -> None:
    path = tmp_path / "p000.agent-3.pt"
    pair = LearnerPair(AgentConfig(), 0)
    run(pair, 2)
    pair.save(path)
    write(path)
    with pytest.raises(AgentError, match=words) as info:
        LearnerPair.load(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_checkpoint_that_would_run_code_is_refused_without_running_it(tmp_path) -> None:
    import pickle

    path, marker = tmp_path / "evil.pt", tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    torch.save({"format": "x", "evil": Evil()}, path, pickle_module=pickle)
    with pytest.raises(AgentError, match="not a readable checkpoint"):
        LearnerPair.load(path)
    assert not marker.exists()
