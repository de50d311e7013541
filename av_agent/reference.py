"""The plain reference: what the fast path must equal, written the obvious way.

Two ``nn.Sequential`` nets, ``torch.optim.Adam`` (defaults but the learning rate), ``MSELoss``
and a standard autograd loop, one network after the other. The parity test trains this and
``StackedTrainer`` from the same initial weights on the same batch and demands the same
parameters; the benchmark times both on identical data.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from av_agent.config import MODELS, UNAWARE_INPUTS, AgentConfig
from av_agent.memory import Batch
from av_agent.network import Params, to_sequential
from av_agent.targets import td_targets, transition_rewards


class PlainPair:
    """The unaware and aware nets as independent ``nn.Sequential`` + ``Adam`` pairs."""

    def __init__(self, params: Params, learning_rate: float) -> None:
        self.nets = [to_sequential(params, k) for k in range(len(MODELS))]
        self.optims = [torch.optim.Adam(net.parameters(), lr=learning_rate) for net in self.nets]
        self._loss = nn.MSELoss()
        self._x: list[torch.Tensor] = []
        self._a = torch.zeros(0, 1, dtype=torch.int64)
        self._y: list[torch.Tensor] = []

    def load(self, obs: np.ndarray, actions: np.ndarray, targets: np.ndarray) -> None:
        """Normalised observations (N, 9), actions (N,), targets (N,) or (2, N)."""
        dtype = next(self.nets[0].parameters()).dtype  # float32, or float64 in parity tests
        x = torch.from_numpy(np.ascontiguousarray(obs)).to(dtype)
        self._x = [x[:, :UNAWARE_INPUTS].contiguous(), x]
        self._a = torch.from_numpy(np.asarray(actions, dtype=np.int64)).unsqueeze(1)
        y = torch.as_tensor(np.asarray(targets)).to(dtype)
        self._y = [y, y] if y.dim() == 1 else [y[0], y[1]]

    def step(self) -> None:
        """One gradient step of each network."""
        for net, optim, x, y in zip(self.nets, self.optims, self._x, self._y, strict=True):
            q = net(x).gather(1, self._a).squeeze(1)
            loss = self._loss(q, y)
            optim.zero_grad()
            loss.backward()
            optim.step()

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Same keys as ``LearnerPair.state_dict()``."""
        return {f"{model}.{key}": value.detach().clone()
                for model, net in zip(MODELS, self.nets, strict=True)
                for key, value in net.state_dict().items()}


class PlainLearner:
    """``LearnerPair.fit`` written the obvious way, for any target: a ``PlainPair``, and for
    the bootstrapping targets deep-copied target networks on the same sync schedule."""

    def __init__(self, params: Params, config: AgentConfig) -> None:
        self.pair = PlainPair(params, config.learning_rate)
        self.config = config
        self.steps = 0
        self.target_nets: list[nn.Sequential] = []

    def fit(self, batch: Batch) -> None:
        cfg, pair = self.config, self.pair
        if cfg.target == "mc":
            pair.load(batch.obs, batch.actions, batch.mc_targets)
        for i in range(cfg.iterations):
            if cfg.target != "mc":
                sync = self.steps % cfg.target_sync == 0
                if sync:
                    self.target_nets = copy.deepcopy(pair.nets)
                if sync or i == 0:
                    x = torch.from_numpy(batch.next_obs)
                    with torch.no_grad():
                        next_q = torch.stack([self.target_nets[0](x[:, :UNAWARE_INPUTS]),
                                              self.target_nets[1](x)])
                    y = td_targets(torch.from_numpy(transition_rewards(batch, cfg.target)),
                                   torch.from_numpy(batch.dones), next_q, cfg.gamma)
                    pair.load(batch.obs, batch.actions, y.numpy())
            pair.step()
            self.steps += 1
