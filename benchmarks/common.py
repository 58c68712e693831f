"""Helpers shared by the benchmarks: filling a replay buffer and timing updates.

Benchmarks run as scripts (`python benchmarks/NAME.py`, from any directory: a script's own folder is
on its import path), so they import this module as `common`.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import torch

from rbf_tutorial import Agent


def fill(agent: Agent, n: int) -> None:
    """Observe n steps of uniformly random actions (seeded), so that updates can sample batches."""
    env, rng = agent.env, np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for _ in range(n):
        action = rng.uniform(agent.action_low, agent.action_high).astype(np.float32)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        agent.observe(obs, action, float(reward), next_obs, terminated, truncated)
        obs = env.reset()[0] if terminated or truncated else next_obs


def time_updates(agent: Agent, repeats: int, warmup: int = 3) -> float:
    """Median seconds of one agent.update() over `repeats`, after `warmup` untimed ones."""
    sync = torch.cuda.synchronize if agent.device.type == "cuda" else (lambda: None)
    for _ in range(warmup):
        agent.update()
    sync()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        agent.update()
        sync()
        times.append(time.perf_counter() - t)
    return statistics.median(times)
