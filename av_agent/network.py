"""The Q-network of both models, stored as one stacked parameter set in one flat buffer.

Each model is the paper's network: inputs (8 unaware | 9 aware) -> 32 ReLU -> 32 ReLU -> 3
(FAST, SLOW, BRAKE). Both models live in one float32 buffer so the optimiser is one call over
one tensor and the training step is batched matmuls over a leading model axis (0 = unaware,
1 = aware). The unaware model is stored with 9 inputs whose music weight is fixed at exactly
zero: it is fed a zeroed music column, so that weight's gradient is exactly 0 and Adam leaves
it at 0 forever, i.e. it *is* the 8-input network (``to_sequential`` returns that 8-input net).

Weights are stored ``x @ W`` way round (in, out), the transpose of ``nn.Linear.weight``; the
first layer's bias is an extra input row fed by a constant 1 column, which saves a bias add
and a bias-gradient reduction per step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import nn

from av_agent import layout
from av_agent.config import N_ACTIONS, OBS_SIZE, UNAWARE_INPUTS
from av_agent.layout import n_params, shapes


class Params(NamedTuple):
    """Views into the flat buffer; every leading axis is the model axis."""

    w1: torch.Tensor  # (2, 10, H): rows 0-8 input weights, row 9 the bias
    w2: torch.Tensor  # (2, H, H)
    b2: torch.Tensor  # (2, 1, H)
    w3: torch.Tensor  # (2, H, 3)
    b3: torch.Tensor  # (2, 1, 3)


def views(flat: torch.Tensor, hidden: int) -> Params:
    out, offset = [], 0
    for shape in shapes(hidden):
        size = math.prod(shape)
        out.append(flat[offset:offset + size].view(shape))
        offset += size
    return Params(*out)


def init_flat(hidden: int, generator: torch.Generator, shared: bool) -> torch.Tensor:
    """nn.Linear's default initialisation, U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weights
    and biases, drawn from ``generator``; with ``shared`` the aware model copies the unaware
    one and gets a zero music weight (see AgentConfig.shared_init)."""
    flat = torch.zeros(n_params(hidden))
    p = views(flat, hidden)
    for k, n_in in enumerate((UNAWARE_INPUTS, OBS_SIZE)):
        if shared and k == 1:
            for t in p:  # the unaware music row is 0, so the copy's is too
                t[1].copy_(t[0])
            break
        # Weight then bias per layer, the order nn.Linear's reset_parameters uses.
        _uniform(p.w1[k, :n_in], n_in, generator)
        _uniform(p.w1[k, OBS_SIZE], n_in, generator)
        _uniform(p.w2[k], hidden, generator)
        _uniform(p.b2[k], hidden, generator)
        _uniform(p.w3[k], hidden, generator)
        _uniform(p.b3[k], hidden, generator)
    return flat


def _uniform(t: torch.Tensor, fan_in: int, generator: torch.Generator) -> None:
    bound = 1.0 / math.sqrt(fan_in)
    t.copy_(torch.rand(t.shape, generator=generator) * (2 * bound) - bound)


def forward(p: Params, k: int, x: torch.Tensor) -> torch.Tensor:
    """Q-values of model ``k`` for normalised observations ``x`` (B, 9) -> (B, 3)."""
    n_in = UNAWARE_INPUTS if k == 0 else OBS_SIZE
    h = torch.relu(x[:, :n_in] @ p.w1[k, :n_in] + p.w1[k, OBS_SIZE])
    h = torch.relu(h @ p.w2[k] + p.b2[k, 0])
    return h @ p.w3[k] + p.b3[k, 0]


def to_sequential(p: Params, k: int) -> nn.Sequential:
    """Model ``k`` as a stand-alone ``nn.Sequential`` (8 inputs for the unaware model)."""
    n_in, hidden = (UNAWARE_INPUTS if k == 0 else OBS_SIZE), p.w2.shape[-1]
    linears = [nn.Linear(n_in, hidden), nn.Linear(hidden, hidden), nn.Linear(hidden, N_ACTIONS)]
    net = nn.Sequential(linears[0], nn.ReLU(), linears[1], nn.ReLU(), linears[2])
    with torch.no_grad():
        for layer, (w, b) in zip(linears, layout.layers(p, k), strict=True):
            layer.weight.copy_(w.T)
            layer.bias.copy_(b)
    return net


def state_dict(p: Params) -> dict[str, torch.Tensor]:
    """Both models in ``nn.Sequential`` naming, e.g. ``aware.0.weight`` (out, in); copies."""
    return {name: t.clone() for name, t in layout.named_layers(p)}
