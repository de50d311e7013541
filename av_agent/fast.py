"""The fast training step: both models, one batch, hand-written backward, one fused Adam.

Why not autograd: at 60-120 rows x 32 units a step is ~1.3 MFLOP, so a plain torch loop
(two nets, graph building, two optimisers) spends >90% of its ~450 us per network in op
dispatch. Here one iteration of BOTH models is 8 batched matmuls, 2 in-place ReLUs, 2 mask
ops, 3 small elementwise ops, 2 bias reductions and one fused Adam call over the single
flat parameter buffer, with every intermediate preallocated. The maths is exactly that of
``nn.Sequential`` + ``MSELoss`` + ``torch.optim.Adam`` (tests/test_agent_fast.py checks it
against that plain loop).
"""

from __future__ import annotations

import numpy as np
import torch

from av_agent.config import N_ACTIONS, OBS_SIZE
from av_agent.layout import N_MODELS
from av_agent.network import Params, forward, views
from av_agent.observation import MUSIC

BETAS = (0.9, 0.999)  # torch.optim.Adam defaults, kept
EPS = 1e-8
# A unit that is dead on the whole batch has gradient exactly 0, and Adam's first moment then
# decays by 0.9 a step into denormal floats, which make the fused update ~6x slower. Moments
# below FLUSH_BELOW are zeroed every FLUSH_EVERY steps (before 0.9^k can carry them from 1e-30
# to the denormal range, k ~ 170). Invisible in the weights: the largest update such a moment
# could make is lr * 1e-30 / eps = 1e-25, lost when added to any weight above ~1e-18.
FLUSH_BELOW = 1e-30
FLUSH_EVERY = 128
_threshold_backward = torch.ops.aten.threshold_backward.grad_input


def fused_adam_available() -> bool:
    """Whether this torch has the CPU fused Adam kernel (torch >= 2.4)."""
    try:
        p, s = torch.zeros(1), torch.ones(())
        torch._fused_adam_([p], [p.clone()], [p.clone()], [p.clone()], [], [s], lr=0.1,
                           beta1=0.9, beta2=0.999, weight_decay=0.0, eps=EPS, amsgrad=False,
                           maximize=False)
        return True
    except (AttributeError, RuntimeError, TypeError, NotImplementedError):
        return False


class StackedTrainer:
    """Owns the flat parameter buffer's gradient and Adam state; trains on one loaded batch."""

    def __init__(self, flat: torch.Tensor, hidden: int, learning_rate: float,
                 fused: bool | None = None,
                 moments: tuple[torch.Tensor, torch.Tensor] | None = None) -> None:
        """``moments``: Adam's (exp_avg, exp_avg_sq) to carry on from; zeros if None."""
        self.flat = flat
        self.hidden = hidden
        self.learning_rate = learning_rate
        self.grad = torch.zeros_like(flat)
        self.exp_avg, self.exp_avg_sq = moments or (torch.zeros_like(flat),
                                                    torch.zeros_like(flat))
        self.steps = 0
        self._step_t = torch.zeros(())
        self._fused = fused_adam_available() if fused is None else fused
        self.flush = True  # tests switch it off to show it changes no weight
        self.p = views(flat, hidden)
        self.g = views(self.grad, hidden)
        self._w2t = self.p.w2.transpose(1, 2)
        self._w3t = self.p.w3.transpose(1, 2)
        self._store: dict[str, torch.Tensor] = {}
        self._ws: tuple[torch.Tensor, ...] = ()
        self.n_rows = 0

    def load(self, obs: np.ndarray, actions: np.ndarray) -> None:
        """Set the batch: normalised observations (N, 9) and the actions taken (N,)."""
        n, h, m = obs.shape[0], self.hidden, N_MODELS
        xa = self._buf("xa", (m, n, OBS_SIZE + 1))
        xa[:, :, :OBS_SIZE] = torch.from_numpy(obs)
        xa[:, :, OBS_SIZE] = 1.0  # feeds the first layer's bias row
        xa[0, :, MUSIC] = 0.0  # the unaware model never sees the music
        xat = self._buf("xat", (m, OBS_SIZE + 1, n))
        xat.copy_(xa.transpose(1, 2))
        onehot = self._buf("onehot", (m, n, N_ACTIONS))
        onehot.zero_()
        # d(mean squared error)/dQ = 2 (Q - y) / N at the taken action, 0 elsewhere.
        onehot[:, torch.arange(n), torch.from_numpy(actions)] = 2.0 / n
        h1, h2 = self._buf("h1", (m, n, h)), self._buf("h2", (m, n, h))
        self._ws = (xa, xat, h1, h2, self._buf("q", (m, n, N_ACTIONS)),
                    self._buf("dq", (m, n, N_ACTIONS)), self._buf("dh1", (m, n, h)),
                    self._buf("dh2", (m, n, h)), onehot, self._buf("neg_yoh", (m, n, N_ACTIONS)),
                    h1.transpose(1, 2), h2.transpose(1, 2))
        self.n_rows = n

    def set_targets(self, targets: torch.Tensor) -> None:
        """Targets (N,) shared by both models, or (2, N) one row per model."""
        onehot, neg_yoh = self._ws[8], self._ws[9]
        y = targets.reshape(-1, self.n_rows, 1) if targets.dim() == 2 else targets.view(1, -1, 1)
        torch.mul(onehot, y, out=neg_yoh)
        neg_yoh.neg_()

    def step(self) -> None:
        """One gradient step of both models on the loaded batch."""
        p, g, bmm = self.p, self.g, torch.bmm
        xa, xat, h1, h2, q, dq, dh1, dh2, onehot, neg_yoh, h1t, h2t = self._ws
        bmm(xa, p.w1, out=h1)
        h1.relu_()
        torch.baddbmm(p.b2, h1, p.w2, out=h2)
        h2.relu_()
        torch.baddbmm(p.b3, h2, p.w3, out=q)
        torch.addcmul(neg_yoh, q, onehot, out=dq)
        bmm(h2t, dq, out=g.w3)
        torch.sum(dq, 1, keepdim=True, out=g.b3)
        bmm(dq, self._w3t, out=dh2)
        _threshold_backward(dh2, h2, 0.0, grad_input=dh2)
        bmm(h1t, dh2, out=g.w2)
        torch.sum(dh2, 1, keepdim=True, out=g.b2)
        bmm(dh2, self._w2t, out=dh1)
        _threshold_backward(dh1, h1, 0.0, grad_input=dh1)
        bmm(xat, dh1, out=g.w1)
        self.steps += 1
        self._adam()
        if self.steps % FLUSH_EVERY == 0 and self.flush:
            self.flush_tiny_moments()

    def flush_tiny_moments(self) -> None:
        for moment in (self.exp_avg, self.exp_avg_sq):
            moment.masked_fill_(moment.abs() < FLUSH_BELOW, 0.0)

    def last_loss(self) -> torch.Tensor:
        """Each model's MSE at the last step's forward pass, (2,); from the saved residual."""
        dq = self._ws[5]
        return dq.square().sum(dim=(1, 2)) * (self.n_rows / 4.0)

    def q_of(self, params: Params, obs: torch.Tensor) -> torch.Tensor:
        """Both models' Q-values for normalised obs (N, 9) under ``params`` -> (2, N, 3)."""
        return torch.stack([forward(params, k, obs) for k in range(N_MODELS)])

    def _adam(self) -> None:
        if self._fused:
            self._step_t.fill_(self.steps)
            torch._fused_adam_([self.flat], [self.grad], [self.exp_avg], [self.exp_avg_sq], [],
                               [self._step_t], lr=self.learning_rate, beta1=BETAS[0],
                               beta2=BETAS[1], weight_decay=0.0, eps=EPS, amsgrad=False,
                               maximize=False)
            return
        # torch.optim.Adam's single-tensor update, verbatim, for torch without the kernel.
        b1, b2 = BETAS
        self.exp_avg.lerp_(self.grad, 1 - b1)
        self.exp_avg_sq.mul_(b2).addcmul_(self.grad, self.grad, value=1 - b2)
        bias1, bias2 = 1 - b1 ** self.steps, 1 - b2 ** self.steps
        denom = (self.exp_avg_sq.sqrt() / bias2 ** 0.5).add_(EPS)
        self.flat.addcdiv_(self.exp_avg, denom, value=-self.learning_rate / bias1)

    def _buf(self, name: str, shape: tuple[int, ...]) -> torch.Tensor:
        # A contiguous prefix of a grow-only store: no allocation once the largest batch is seen.
        size = int(np.prod(shape))
        store = self._store.get(name)
        if store is None or store.numel() < size:
            store = torch.empty(max(size, 2 * (store.numel() if store is not None else 0)),
                                dtype=self.flat.dtype)
            self._store[name] = store
        return store[:size].view(shape)
