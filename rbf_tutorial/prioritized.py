"""Proportional prioritized replay (Schaul et al. 2015) on a sum-tree (DESIGN.md §3).

The importance-weight exponent's schedule is `schedules.annealed_beta`.
"""

from __future__ import annotations

import numpy as np

from .replay import Batch, ReplayBuffer
from .sum_tree import SumTree


class PrioritizedReplay(ReplayBuffer):
    """P(i) = p_i^alpha / sum_k p_k^alpha; new transitions enter at the current max priority;
    importance weights (N P(i))^-beta are normalised by their max over the batch."""

    STATE_KEYS = ReplayBuffer.STATE_KEYS | {"priorities", "max_priority"}

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        action_dim: int,
        rng: np.random.Generator,
        alpha: float = 0.1,
        eps: float = 1e-6,
    ):
        super().__init__(capacity, obs_dim, action_dim, rng)
        self.alpha, self.eps = float(alpha), float(eps)
        self.tree = SumTree(capacity)
        self.max_priority = 1.0

    def add(self, obs, action, reward: float, next_obs, terminated: bool, steps: int = 1) -> int:
        i = super().add(obs, action, reward, next_obs, terminated, steps)
        self.tree.update(i, self.max_priority**self.alpha)
        return i

    def sample(self, batch_size: int, beta: float = 0.4) -> Batch:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        indices = self.tree.sample(batch_size, self.rng)
        probabilities = self.tree[indices] / self.tree.total
        weights = (self.size * probabilities) ** (-beta)
        batch = self.gather(indices)
        batch.weights = (weights / weights.max()).astype(np.float32)
        return batch

    def update_priorities(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """priorities [K] >= 0 (|TD error| or the per-sample quantile loss), eps is added here."""
        priorities = np.asarray(priorities, dtype=np.float64) + self.eps
        if not np.all(np.isfinite(priorities)):
            raise ValueError("priorities must be finite")
        self.tree.update(indices, priorities**self.alpha)
        self.max_priority = max(self.max_priority, float(priorities.max()))

    def state_dict(self) -> dict:
        state = super().state_dict()
        state.update(priorities=self.tree[np.arange(self.size)].copy(), max_priority=self.max_priority)
        return state

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        if self.size:
            self.tree.update(np.arange(self.size), np.asarray(state["priorities"]))
        self.max_priority = float(state["max_priority"])
