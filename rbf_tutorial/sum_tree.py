"""A sum-tree: O(log n) priority updates and proportional sampling (Schaul et al. 2015)."""

from __future__ import annotations

import numpy as np


class SumTree:
    """Binary tree whose leaves hold priorities and whose inner nodes hold the sums below them.

    Stored as one float64 array: node 1 is the root, node k has children 2k and 2k + 1, and the
    leaves sit at [leaf_offset, leaf_offset + capacity).
    """

    def __init__(self, capacity: int):
        if capacity <= 0:
            raise ValueError(f"capacity must be a positive integer, got {capacity}")
        self.capacity = int(capacity)
        self.leaf_offset = 1 << max(0, (self.capacity - 1).bit_length())  # next power of two
        self.tree = np.zeros(2 * self.leaf_offset, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    def __getitem__(self, index) -> np.ndarray:
        return self.tree[self.leaf_offset + np.asarray(index)]

    def update(self, indices, priorities) -> None:
        """Set the priorities of leaves `indices` [K] to `priorities` [K] (>= 0), then re-sum."""
        indices = np.atleast_1d(np.asarray(indices, dtype=np.int64))
        priorities = np.broadcast_to(np.asarray(priorities, dtype=np.float64), indices.shape)
        if indices.size and (indices.min() < 0 or indices.max() >= self.capacity):
            raise ValueError(
                f"indices must lie in [0, {self.capacity}), got {indices.min()}..{indices.max()}"
            )
        if not np.all(np.isfinite(priorities)) or np.any(priorities < 0):
            raise ValueError("priorities must be finite and non-negative")
        nodes = indices + self.leaf_offset
        self.tree[nodes] = priorities  # with repeated indices the last write wins
        nodes = np.unique(nodes // 2)
        while nodes[0] >= 1:
            self.tree[nodes] = self.tree[2 * nodes] + self.tree[2 * nodes + 1]
            if nodes[0] == 1:
                break
            nodes = np.unique(nodes // 2)

    def find(self, prefix_sums: np.ndarray) -> np.ndarray:
        """Leaf index whose cumulative interval contains each value in [0, total) -> [K] int64."""
        values = np.atleast_1d(np.asarray(prefix_sums, dtype=np.float64))
        nodes = np.ones(values.shape, dtype=np.int64)
        for _ in range(self.leaf_offset.bit_length() - 1):  # every leaf is at the same depth
            left = 2 * nodes
            # Go right only into mass: float round-off near the total must not reach an empty leaf.
            go_right = (values >= self.tree[left]) & (self.tree[left + 1] > 0)
            values = np.where(go_right, values - self.tree[left], values)
            nodes = np.where(go_right, left + 1, left)
        return nodes - self.leaf_offset

    def sample(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """Stratified proportional sample: one uniform draw in each of batch_size equal segments."""
        if self.total <= 0:
            raise ValueError("cannot sample from a sum-tree whose total priority is zero")
        edges = np.arange(batch_size, dtype=np.float64)
        draws = (edges + rng.random(batch_size)) * (self.total / batch_size)
        return self.find(draws)
