"""Monte-Carlo and TD targets, checked against numbers worked out by hand."""

import numpy as np
import torch

from av_agent import mc_targets, td_targets


def test_mc_target_is_gamma_to_the_t_minus_i_times_r_t() -> None:
    # T = 3, r_T = -20, gamma = 0.9: i = 1, 2, 3 -> 0.81 * -20, 0.9 * -20, -20.
    np.testing.assert_allclose(mc_targets(3, -20.0, 0.9), [-16.2, -18.0, -20.0], rtol=1e-6)
    # A crash: r_T = -t - 100 = -112.5; one decision gets r_T itself.
    np.testing.assert_allclose(mc_targets(1, -112.5, 0.9), [-112.5])
    np.testing.assert_allclose(mc_targets(2, -10.0, 0.5), [-5.0, -10.0])
    assert mc_targets(4, -1.0, 0.9).dtype == np.float32


def test_td_target_bootstraps_from_the_max_and_stops_at_the_end() -> None:
    rewards = torch.tensor([0.0, 0.0, -20.0])
    dones = torch.tensor([False, False, True])
    next_q = torch.tensor([[1.0, 5.0, 2.0], [3.0, -1.0, 0.0], [100.0, 100.0, 100.0]])
    # 0 + 0.9 * 5, 0 + 0.9 * 3, -20 (terminal: the 100s are ignored).
    torch.testing.assert_close(td_targets(rewards, dones, next_q, 0.9),
                               torch.tensor([4.5, 2.7, -20.0]))


def test_td_target_per_model() -> None:
    rewards, dones = torch.tensor([0.0, -10.0]), torch.tensor([False, True])
    next_q = torch.tensor([[[-4.0, -2.0, -8.0], [0.0, 0.0, 0.0]],
                           [[-1.0, -6.0, -3.0], [9.0, 9.0, 9.0]]])  # (2 models, N, 3)
    torch.testing.assert_close(td_targets(rewards, dones, next_q, 0.5),
                               torch.tensor([[-1.0, -10.0], [-0.5, -10.0]]))
