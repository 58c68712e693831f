"""The RBF Q-function of RBF-DQN (paper eq. 1 and 2).

    Q(s, a) = sum_i w_i(s, a) v_i(s),    w(s, a) = softmax_i(-beta * ||a - a_i(s)||_2)

Distances are Euclidean (not squared) and computed as sqrt(||a - a_i||^2 + DISTANCE_EPS) so that
the gradient stays finite when an action sits exactly on a centroid.
"""

from __future__ import annotations

import torch
from torch import Tensor

DISTANCE_EPS = 1e-7
NO_GRAD_BLOCK_ELEMENTS = 1 << 19
"""Default kernel entries per block when Q is evaluated without autograd (2 MB of float32: cache-sized)."""


def _check(name: str, tensor: Tensor, ndim: int, expected: str) -> None:
    if not isinstance(tensor, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor of shape {expected}, got {type(tensor).__name__}")
    if tensor.ndim != ndim:
        raise ValueError(f"{name} must have shape {expected}, got {tuple(tensor.shape)}")


def _check_pair(centroids: Tensor, actions: Tensor) -> None:
    _check("centroids", centroids, 3, "[batch, n_centroids, action_dim]")
    _check("actions", actions, 3, "[batch, n_actions, action_dim]")
    if centroids.shape[0] != actions.shape[0] or centroids.shape[2] != actions.shape[2]:
        raise ValueError(
            "centroids [B, N, A] and actions [B, M, A] must agree on B and A, got "
            f"centroids {tuple(centroids.shape)} and actions {tuple(actions.shape)}"
        )


def _needs_grad(*tensors: Tensor) -> bool:
    return torch.is_grad_enabled() and any(t.requires_grad for t in tensors)


def rbf_distances(centroids: Tensor, actions: Tensor) -> Tensor:
    """Euclidean distances between actions and centroids.

    centroids [B, N, A], actions [B, M, A] -> distances [B, M, N].
    """
    _check_pair(centroids, actions)
    if torch.compiler.is_compiling():
        # Under torch.compile (Config.compile) the direct form, which the compiler fuses into one
        # pass without materialising [B, M, N, A]: no matrix product, so no cancellation and no
        # precision switch can reach it.
        difference = actions.unsqueeze(2) - centroids.unsqueeze(1)  # [B, M, N, A]
        return torch.sqrt(difference.square().sum(-1) + DISTANCE_EPS)
    # ||a||^2 + ||c||^2 - 2 a.c as one batched matrix product: no [B, M, N, A] intermediate.
    centroid_sq = (centroids * centroids).sum(-1).unsqueeze(1)  # [B, 1, N]
    action_sq = (actions * actions).sum(-1, keepdim=True)  # [B, M, 1]
    if not _needs_grad(centroids, actions):
        # Without autograd (targets, acting: the [B, N, N] kernels), work in place: no temporaries.
        squared = torch.baddbmm(centroid_sq, actions, centroids.transpose(1, 2), alpha=-2.0)
        return squared.add_(action_sq).clamp_min_(0.0).add_(DISTANCE_EPS).sqrt_()
    squared = torch.baddbmm(centroid_sq + action_sq, actions, centroids.transpose(1, 2), alpha=-2.0)
    return torch.sqrt(squared.clamp_min(0.0) + DISTANCE_EPS)


def rbf_weights(centroids: Tensor, actions: Tensor, beta: float) -> Tensor:
    """Kernel weights softmax_i(-beta ||a - a_i||) (eq. 1).

    centroids [B, N, A], actions [B, M, A] -> weights [B, M, N], each row summing to 1.
    """
    distances = rbf_distances(centroids, actions)
    logits = distances * -beta if distances.requires_grad else distances.mul_(-beta)
    return torch.softmax(logits, dim=-1)


def rbf_q(
    centroids: Tensor,
    values: Tensor,
    actions: Tensor,
    beta: float,
    block_elements: int | None = NO_GRAD_BLOCK_ELEMENTS,
) -> Tensor:
    """Q (or its quantiles) at given actions (eq. 1; the quantile form of sec. 3.2).

    centroids [B, N, A], values [B, N] -> Q [B, M];
    centroids [B, N, A], values [B, N, Q] (quantiles) -> quantiles [B, M, Q].
    block_elements: without autograd, build kernels of more than 4x this many entries in blocks of
    states of about this size (the same result, cache-friendly); None: always in one go.
    """
    _check("centroids", centroids, 3, "[batch, n_centroids, action_dim]")
    if values.ndim not in (2, 3) or values.shape[:2] != centroids.shape[:2]:
        raise ValueError(
            "values must have shape [B, N] or [B, N, Q] matching centroids [B, N, A] = "
            f"{tuple(centroids.shape)}, got {tuple(values.shape)}"
        )
    return _mix(centroids, values, actions, beta, block_elements, at_centroids=False)


def _mix(
    centroids: Tensor,
    values: Tensor,
    actions: Tensor,
    beta: float,
    block_elements: int | None,
    at_centroids: bool,
) -> Tensor:
    mixed = values.unsqueeze(-1) if values.ndim == 2 else values
    if _needs_grad(centroids, values, actions):
        out = torch.bmm(rbf_weights(centroids, actions, beta), mixed)
    else:
        # Without autograd the [B, M, N] kernel is built in blocks of states that stay in cache:
        # its elementwise passes are memory-bound once B * M * N is large (N = 500: 256 MB a pass).
        per_state = actions.shape[1] * centroids.shape[1]
        # small kernels in one go (measured: blocking a [256, 50, 50] kernel costs 6%)
        small = block_elements is None or centroids.shape[0] * per_state <= 4 * block_elements
        rows = centroids.shape[0] if small else max(1, block_elements // per_state)
        out = torch.cat(
            [
                _mix_no_grad(
                    centroids[i : i + rows], mixed[i : i + rows], actions[i : i + rows], beta, at_centroids
                )
                for i in range(0, centroids.shape[0], rows)
            ]
        )
    return out.squeeze(-1) if values.ndim == 2 else out


def _mix_no_grad(
    centroids: Tensor, values: Tensor, actions: Tensor, beta: float, at_centroids: bool = False
) -> Tensor:
    # The softmax unnormalised, in place, then one division: fewer passes over [B, M, N].
    logits = rbf_distances(centroids, actions).mul_(-beta)
    if not at_centroids:
        logits.sub_(logits.amax(-1, keepdim=True))
    # at_centroids (actions are the centroids): row m holds its own centroid at distance
    # sqrt(DISTANCE_EPS), so its largest logit is about 0 and every logit is <= 0: exp cannot overflow
    # and the row sum is >= ~1, never 0. Softmax ignores a constant shift, so the max pass is skipped.
    kernel = logits.exp_()
    return torch.bmm(kernel, values).div_(kernel.sum(-1, keepdim=True))


def q_at_centroids(
    centroids: Tensor, values: Tensor, beta: float, block_elements: int | None = NO_GRAD_BLOCK_ELEMENTS
) -> Tensor:
    """Q at every centroid location of each state: the [B, N, N] kernel applied to the values.

    centroids [B, N, A], values [B, N] -> Q [B, N] (entry m is Q(s, a_m(s))).
    """
    _check("centroids", centroids, 3, "[batch, n_centroids, action_dim]")
    if values.shape != centroids.shape[:2]:
        raise ValueError(
            f"values must have shape [B, N] = {tuple(centroids.shape[:2])} (scalar values), "
            f"got {tuple(values.shape)}"
        )
    return _mix(centroids, values, centroids, beta, block_elements, at_centroids=True)


def greedy_action(
    centroids: Tensor, values: Tensor, beta: float, block_elements: int | None = NO_GRAD_BLOCK_ELEMENTS
) -> tuple[Tensor, Tensor, Tensor]:
    """The best centroid of each state (eq. 2: within O(e^-beta) of the true max over actions).

    centroids [B, N, A], values [B, N] -> (action [B, A], Q at that action [B], index [B]).
    """
    q = q_at_centroids(centroids, values, beta, block_elements)
    best_q, index = q.max(dim=-1)
    action = centroids.gather(1, index.view(-1, 1, 1).expand(-1, 1, centroids.shape[-1])).squeeze(1)
    return action, best_q, index
