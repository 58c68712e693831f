"""A preallocated numpy ring buffer of transitions (uniform replay)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Batch:
    """A sampled batch: numpy arrays, first dimension B."""

    obs: np.ndarray  # [B, obs_dim] float32
    actions: np.ndarray  # [B, action_dim] float32
    rewards: np.ndarray  # [B] float32, raw (clipping happens in the update)
    next_obs: np.ndarray  # [B, obs_dim] float32, s_{t+k}
    terminated: np.ndarray  # [B] float32, 1 where the episode terminated within the k steps
    steps: np.ndarray  # [B] int64, k: the number of rewards summed (bootstrap with gamma^k)
    indices: np.ndarray  # [B] int64, positions in the buffer
    weights: np.ndarray | None = None  # [B] float32 importance weights (prioritized replay only)


class ReplayBuffer:
    """Fixed-capacity FIFO storage; all sampling draws from the generator it was given."""

    def __init__(self, capacity: int, obs_dim: int, action_dim: int, rng: np.random.Generator):
        if capacity <= 0:
            raise ValueError(f"capacity must be a positive integer, got {capacity}")
        self.capacity, self.rng = int(capacity), rng
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, action_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.steps = np.ones(capacity, dtype=np.int64)
        self.position = 0  # next slot to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, action, reward: float, next_obs, terminated: bool, steps: int = 1) -> int:
        """Store one transition; returns the slot it went to (the oldest is overwritten when full)."""
        i = self.position
        self.obs[i], self.actions[i], self.rewards[i] = obs, action, reward
        self.next_obs[i], self.terminated[i], self.steps[i] = next_obs, float(terminated), steps
        self.position = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return i

    def gather(self, indices: np.ndarray) -> Batch:
        """The transitions at these positions as a Batch (no weights)."""
        return Batch(
            self.obs[indices],
            self.actions[indices],
            self.rewards[indices],
            self.next_obs[indices],
            self.terminated[indices],
            self.steps[indices],
            indices,
        )

    def sample(self, batch_size: int) -> Batch:
        """Uniform sample with replacement."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        return self.gather(self.rng.integers(0, self.size, size=batch_size))

    _ARRAYS = ("obs", "actions", "rewards", "next_obs", "terminated", "steps")
    STATE_KEYS = frozenset(_ARRAYS) | {"position", "size"}
    """The keys of state_dict()."""

    def state_dict(self) -> dict:
        """The stored transitions (only the filled part) and the write position."""
        state = {name: getattr(self, name)[: self.size].copy() for name in self._ARRAYS}
        state.update(position=self.position, size=self.size)
        return state

    def load_state_dict(self, state: dict) -> None:
        size = int(state["size"])
        if size > self.capacity:
            raise ValueError(f"saved buffer holds {size} transitions, more than capacity {self.capacity}")
        for name in self._ARRAYS:
            array, expected = np.asarray(state[name]), (size, *getattr(self, name).shape[1:])
            if array.shape != expected:
                raise ValueError(f"saved buffer's {name} has shape {array.shape}, expected {expected}")
        for name in self._ARRAYS:
            getattr(self, name)[:size] = np.asarray(state[name])
        self.position, self.size = int(state["position"]), size
