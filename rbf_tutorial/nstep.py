"""n-step returns (eq. 8), right at terminations and at time-limit truncations."""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np


class NStepTransition(NamedTuple):
    obs: np.ndarray  # s_t
    action: np.ndarray  # a_t
    reward: float  # sum_{m<k} gamma^m r_{t+m}
    next_obs: np.ndarray  # s_{t+k}
    terminated: bool  # the episode terminated at step t+k-1: no bootstrap
    steps: int  # k, the number of rewards summed: bootstrap with gamma^k


class NStepAccumulator:
    """Turns one-step transitions into n-step ones.

    A full window of n steps is emitted as soon as it exists. When the episode ends, every window
    still open is emitted with the rewards it has (k < n): a termination inside a window stops the
    sum and the bootstrap; a truncation stops the sum but still bootstraps from the last state.
    """

    def __init__(self, n: int, gamma: float):
        if n < 1:
            raise ValueError(f"n_step must be a positive integer, got {n}")
        self.n, self.gamma = int(n), float(gamma)
        self._window: deque = deque()

    def __len__(self) -> int:
        return len(self._window)

    def _emit_oldest(self, next_obs, terminated: bool) -> NStepTransition:
        obs, action = self._window[0][0], self._window[0][1]
        reward = sum(self.gamma**m * r for m, (_, _, r) in enumerate(self._window))
        transition = NStepTransition(obs, action, float(reward), next_obs, terminated, len(self._window))
        self._window.popleft()
        return transition

    def push(
        self, obs, action, reward: float, next_obs, terminated: bool, truncated: bool
    ) -> list[NStepTransition]:
        """Add one environment step; returns the n-step transitions that are now complete."""
        self._window.append((obs, action, float(reward)))
        out = []
        if terminated or truncated:
            while self._window:
                out.append(self._emit_oldest(next_obs, bool(terminated)))
        elif len(self._window) == self.n:
            out.append(self._emit_oldest(next_obs, False))
        return out

    def reset(self) -> None:
        """Drop an unfinished window (a new episode started without an end signal)."""
        self._window.clear()
