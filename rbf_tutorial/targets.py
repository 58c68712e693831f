"""Bootstrap targets for scalar and quantile heads, plain or double (eq. 5, Algorithm 1).

Efficient form (DESIGN.md §7): the argmax uses the mean over quantiles folded into the value head
(N outputs, not N x Q); only the chosen action's row of quantiles is mixed; each network runs its
value module once per batch.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .networks import RBFQNetwork
from .rbf import greedy_action, rbf_weights


@torch.no_grad()
def bootstrap_target(
    online: RBFQNetwork,
    target: RBFQNetwork,
    next_obs: Tensor,
    rewards: Tensor,
    discounts: Tensor,
    double: bool,
) -> Tensor:
    """r + discount * Q_target(s', a*): returns [B] for scalar heads, [B, Q] for quantile heads.

    next_obs [B, obs_dim], rewards [B], discounts [B] (gamma^k, zero where the episode terminated).
    a* = argmax over centroids of Q_online(s', .) when double, of Q_target(s', .) otherwise.
    """
    if rewards.ndim != 1 or discounts.shape != rewards.shape or next_obs.shape[0] != rewards.shape[0]:
        raise ValueError(
            f"expected next_obs [B, obs_dim], rewards [B], discounts [B], got "
            f"{tuple(next_obs.shape)}, {tuple(rewards.shape)}, {tuple(discounts.shape)}"
        )
    target_centroids = target.locations(next_obs)
    target_values = target.values(next_obs)  # [B, N] or [B, N, Q]
    if double:  # eq. 5: the online network picks, the target network evaluates
        best_action, _, _ = online.greedy(next_obs)
    else:
        mean_values = target_values.mean(-1) if target.distributional else target_values
        best_action, _, _ = greedy_action(target_centroids, mean_values, target.beta, target.block_elements)
    weights = rbf_weights(target_centroids, best_action.unsqueeze(1), target.beta)  # [B, 1, N]
    if target.distributional:
        next_q = torch.bmm(weights, target_values).squeeze(1)  # [B, Q]: only a*'s row is mixed
        return rewards.unsqueeze(1) + discounts.unsqueeze(1) * next_q
    next_q = torch.bmm(weights, target_values.unsqueeze(-1)).view(-1)
    return rewards + discounts * next_q
