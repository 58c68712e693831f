"""Per-sample losses: the scalar TD loss and the quantile Huber loss (paper sec. 3.2, Algorithm 1;
DESIGN.md §3).

Both return one loss per sample so that prioritized replay can use them as priorities; optional
importance weights multiply the per-sample losses.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def _apply_weights(loss: Tensor, weights: Tensor | None) -> Tensor:
    if weights is None:
        return loss
    if weights.shape != loss.shape:
        raise ValueError(f"weights must have shape [B] = {tuple(loss.shape)}, got {tuple(weights.shape)}")
    return loss * weights


def td_loss(pred: Tensor, target: Tensor, kind: str = "mse", weights: Tensor | None = None) -> Tensor:
    """Per-sample TD loss: pred [B], target [B] -> [B]. kind 'mse' (u^2) or 'huber' (kappa 1)."""
    if pred.ndim != 1 or pred.shape != target.shape:
        raise ValueError(
            f"pred and target must both have shape [B], got {tuple(pred.shape)} and {tuple(target.shape)}"
        )
    if kind == "mse":
        loss = (target - pred).pow(2)
    elif kind == "huber":
        loss = F.huber_loss(pred, target, reduction="none", delta=1.0)
    else:
        raise ValueError(f"td loss kind must be 'mse' or 'huber', got {kind!r}")
    return _apply_weights(loss, weights)


def quantile_midpoints(n_quantiles: int, device=None, dtype=torch.float32) -> Tensor:
    """tau_i = (2i - 1) / (2Q), i = 1..Q -> [Q]."""
    return (torch.arange(n_quantiles, device=device, dtype=dtype) + 0.5) / n_quantiles


def quantile_huber_loss(
    pred: Tensor, target: Tensor, kappa: float = 1.0, weights: Tensor | None = None, reduction: str = "sum"
) -> Tensor:
    """Quantile Huber loss per sample (QR-DQN): pred [B, Q], target [B, Q'] -> [B].

    rho_i(u) = |tau_i - 1{u < 0}| * Huber_kappa(u) / kappa with u = target_j - pred_i, summed over the
    predicted quantiles i ('sum'; 'mean' divides by Q as the authors' code does) and averaged over
    the target samples j.
    """
    if pred.ndim != 2 or target.ndim != 2 or pred.shape[0] != target.shape[0]:
        raise ValueError(
            f"pred must be [B, Q] and target [B, Q'] with the same B, got "
            f"{tuple(pred.shape)} and {tuple(target.shape)}"
        )
    if reduction not in ("sum", "mean"):
        raise ValueError(f"reduction must be 'sum' or 'mean', got {reduction!r}")
    tau = quantile_midpoints(pred.shape[1], pred.device, pred.dtype)
    u = target.unsqueeze(1) - pred.unsqueeze(2)  # [B, Q(i), Q'(j)]
    huber = (
        F.huber_loss(
            pred.unsqueeze(2).expand_as(u), target.unsqueeze(1).expand_as(u), reduction="none", delta=kappa
        )
        / kappa
    )
    rho = (tau.view(1, -1, 1) - (u.detach() < 0).to(pred.dtype)).abs() * huber
    loss = rho.mean(dim=2)
    loss = loss.sum(dim=1) if reduction == "sum" else loss.mean(dim=1)
    return _apply_weights(loss, weights)
