"""Regression targets for Q(s_i, a_i).

Monte-Carlo (the paper's default, section III-D): "the discounted reward was back-propagated
from the end of each episode (i.e. trial) to all the <s, a, s'> elements of an episode of
length T, i.e., for the i-th <s, a, s'> tuple in the episode, r = gamma^(T-i) * r^T", with the
episode reward r^T = -t - 100 * crashed. i counts decisions from 1, so the last decision is
regressed on r^T itself and the first on gamma^(T-1) * r^T.

TD (offered as a setting): the standard one-step target y_i = r_i + gamma * max_a Q'(s_{i+1}, a)
with Q' a periodically copied target network, no bootstrap after the last decision, and the
per-decision reward r_i = 0 except r_T at the last decision (the paper only defines the
episode reward).
"""

from __future__ import annotations

import numpy as np
import torch


def mc_targets(length: int, reward: float, gamma: float) -> np.ndarray:
    """gamma^(T-i) * r_T for i = 1..T, as float32."""
    powers = np.arange(length - 1, -1, -1, dtype=np.float64)
    return (gamma ** powers * reward).astype(np.float32)


def td_targets(rewards: torch.Tensor, dones: torch.Tensor, next_q: torch.Tensor,
               gamma: float) -> torch.Tensor:
    """r_i + gamma * (1 - done_i) * max_a next_q[..., i, a].

    rewards, dones: (N,); next_q: (..., N, 3), the target network at s_{i+1} (any values at
    terminal rows, they are masked). Returns (..., N).
    """
    bootstrap = next_q.amax(dim=-1) * (~dones).to(next_q.dtype)
    return rewards + gamma * bootstrap
