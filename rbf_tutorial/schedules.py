"""The two schedules of training: epsilon for exploration and PER's importance-weight exponent."""

from __future__ import annotations


def epsilon_at(step: int, steps_per_episode: int, exponent: float) -> float:
    """Exploration rate after `step` environment steps (DESIGN.md §4):
    eps = min(1, (step / steps_per_episode) ** (-1 / exponent)).

    The original RBF-DQN code counted episodes instead, 1 / episode ** (1 / exponent); counting
    steps makes the schedule independent of how long early episodes are.
    """
    if step <= 0:
        return 1.0
    return min(1.0, (step / steps_per_episode) ** (-1.0 / exponent))


def annealed_beta(step: int, total_steps: int, start: float = 0.4, end: float = 1.0) -> float:
    """Prioritized replay's importance-weight exponent, linear from `start` at step 0 to `end` at
    total_steps (DESIGN.md §3), constant after."""
    fraction = min(max(step / max(total_steps, 1), 0.0), 1.0)
    return start + fraction * (end - start)
