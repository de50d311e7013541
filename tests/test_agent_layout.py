"""av_agent.layout draws torch's initial weights without torch: bit for bit what
network.init_flat draws from a torch.Generator, for any seed, width and init mode."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from av_agent import layout
from av_agent.network import init_flat, state_dict, views

SEEDS = [0, 1, 5489, 2**31 - 1, 2**32 - 1, 2**32, 2**63 + 12345, 2**64 - 1,
         *[int(s) for s in np.random.SeedSequence(11).generate_state(6, np.uint64)]]


@pytest.mark.parametrize("seed", SEEDS)
def test_successive_draws_equal_torch_rand(seed: int) -> None:
    ours, gen = layout.TorchCPURand(seed), torch.Generator().manual_seed(seed)
    for n in (1, 3, 17, 256, 1000, 625):  # 625: across MT19937's 624-word refill
        np.testing.assert_array_equal(ours.rand(n), torch.rand(n, generator=gen).numpy())


@pytest.mark.parametrize("hidden", [8, 32, 64, 128])
@pytest.mark.parametrize("shared", [True, False])
def test_the_initial_weights_equal_torch_s(hidden: int, shared: bool) -> None:
    for seed in SEEDS[:: 3]:
        expected = init_flat(hidden, torch.Generator().manual_seed(seed), shared).numpy()
        got = layout.init_params(hidden, seed, shared)
        assert got.dtype == np.float32
        assert got.tobytes() == expected.tobytes(), (hidden, shared, seed)


def test_the_numpy_layer_names_match_the_torch_state_dict() -> None:
    flat = layout.init_params(32, 3, False)
    expected = state_dict(views(torch.from_numpy(flat), 32))
    ours = dict(layout.named_layers(layout.array_views(flat, 32)))
    assert list(ours) == list(expected)
    for name, tensor in expected.items():
        np.testing.assert_array_equal(ours[name], tensor.numpy(), err_msg=name)
