"""Diagnostics of a training run: the quantities that explain why one learns or fails (DESIGN.md 8.30).

    from rbf_tutorial import RBFDQN, Diagnostics, preset
    diagnostics = Diagnostics("runs/hopper/diagnostics.csv")
    RBFDQN(preset("Hopper-v5", "vanilla", "cpu")).learn(callback=diagnostics, run_dir="runs/hopper")
    diagnostics.rows[-1]["q_bias"]          # or read the CSV, or call the functions below directly

After every evaluation the callback measures, without changing the run (its own environments,
its own random generator for batches, torch's generator restored, no gradient left on the
parameters):

- **value estimates**: Q(s_t, a_t) of the greedy action along a few greedy episodes against the
  discounted Monte-Carlo return G_t = sum_k gamma^k r_{t+k} actually collected from there
  (`value_vs_returns`). Q above G is overestimation; a Q that runs away before a collapse is
  divergence. The agent bootstraps through time limits, so its Q estimates the return without one:
  the greedy episodes are played on past the task's time limit for the `horizon` steps after which
  gamma^steps falls below `max_missing` (1% by default: 459 steps at gamma 0.99), and every step
  within the time limit is compared with a return that misses at most that share of its weight.
  The episode returns and lengths, the centroids and the actions are those within the limit. (An
  environment that cuts its own episodes, without gym.make's TimeLimit wrapper, cannot be played on:
  there the steps within `horizon` of the cut are left out, with a warning.) The returns are of the
  raw rewards, while the agent learns from rewards clipped to +-reward_clip: where rewards are
  clipped (`clipped_reward_share` > 0) part of q_bias is the clip's.
- **centroids and actions**: how far the N centroids a_i(s) spread over the action box at the
  visited states (per-dimension standard deviation over centroids, in units of half the range; 0.58
  for uniform spread), the share of centroid coordinates and of greedy action coordinates on a bound
  (within 1% of the range) (`centroid_stats`).
- **the update**: the TD loss and the gradient norms of the value and location modules on a batch
  drawn uniformly from the replay buffer; the share of terminal transitions in the buffer, and of
  rewards beyond the clip (`update_stats`).

Apart from the callback's row, `before_termination` compares Q with the return in the last steps
before each termination (a fall, on the locomotion tasks): whether the agent sees a fall coming
(`python -m rbf_tutorial diagnose --before-termination`).
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from gymnasium.wrappers import TimeLimit

from .agent import Agent
from .errors import ConfigError
from .run_dir import read_csv, write_csv

__all__ = [
    "DIAGNOSTIC_FIELDS",
    "Diagnostics",
    "STEPS_BEFORE",
    "before_termination",
    "centroid_stats",
    "discounted_returns",
    "greedy_episodes",
    "horizon",
    "measure",
    "update_stats",
    "value_vs_returns",
]

BOUND_TOLERANCE = 0.01
"""A coordinate within this fraction of the action range from a bound counts as on the bound."""
MAX_MISSING = 0.01
"""The largest share of its weight a compared Monte-Carlo return may miss (see `horizon`)."""

DIAGNOSTIC_FIELDS = [
    "step",
    "episodes",
    "mean_return",
    "mean_length",
    "q_mean",
    "mc_return_mean",
    "q_bias",
    "q_relative_bias",
    "q_start",
    "mc_return_start",
    "centroid_spread",
    "centroids_on_bounds",
    "greedy_on_bounds",
    "td_loss",
    "grad_norm_values",
    "grad_norm_locations",
    "terminal_share",
    "clipped_reward_share",
    "max_abs_reward",
]
"""diagnostics.csv: one row per evaluation (see the module's docstring for each quantity)."""


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + gamma G_{t+1}, G_T = 0: the discounted return from every step of one episode."""
    rewards = np.asarray(rewards, dtype=np.float64)
    out = np.zeros_like(rewards)
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def horizon(gamma: float, max_missing: float = MAX_MISSING) -> int:
    """The fewest steps h with gamma^h <= max_missing: a discounted return summed over h steps misses
    at most max_missing of its weight (459 at gamma 0.99 and 1%)."""
    if not 0 < max_missing < 1:
        raise ConfigError(f"max_missing must be a fraction between 0 and 1, got {max_missing!r}")
    return math.ceil(math.log(max_missing) / math.log(gamma)) if 0 < gamma < 1 else 0


def _played_past_its_limit(env: gym.Env, past_limit: int) -> tuple[gym.Env, int | None]:
    """(env, its time limit): an outermost TimeLimit wrapper (as gym.make puts it) is replaced by one
    past_limit steps longer; (env, None) when there is none to extend."""
    if not isinstance(env, TimeLimit):
        return env, None
    limit = env.spec.max_episode_steps if env.spec is not None else None
    if limit is None:
        return env, None
    return (TimeLimit(env.env, limit + past_limit) if past_limit else env), limit


def greedy_episodes(
    agent: Agent, n_episodes: int = 5, seed: int | None = None, past_limit: int | None = None
) -> list[dict]:
    """n greedy episodes (mean weights, no dropout), one environment each; per episode the arrays
    obs [T, obs_dim], actions [T, A], rewards [T], q [T] (the online network's Q of the greedy action,
    its mean over quantiles when distributional), `terminated` (the episode as played, extension
    included, ended by a termination; False: cut by a time limit), `length` (the steps within the
    task's time limit: the episode `agent.evaluate` plays) and `extended` (whether it was played on
    past that limit).

    seed: of the first episode (episode i uses seed + i); default the evaluation seeds of
    `agent.evaluate`, 10_000 + 1_000 * agent seed. past_limit: steps to play on past the time limit
    of the environment's TimeLimit wrapper; default `horizon(gamma)`, so that every step within the
    limit has a return missing at most MAX_MISSING of its weight. An environment that cuts its own
    episodes, without gym.make's TimeLimit wrapper, is not extended (`extended` False).
    """
    if not isinstance(n_episodes, int) or n_episodes <= 0:
        raise ConfigError(f"n_episodes must be a positive integer, got {n_episodes!r}")
    past_limit = horizon(agent.config.gamma) if past_limit is None else past_limit
    if not isinstance(past_limit, int) or past_limit < 0:
        raise ConfigError(f"past_limit must be a non-negative integer, got {past_limit!r}")
    seed = (10_000 + 1_000 * (agent.seed or 0)) if seed is None else seed
    episodes = []
    online = agent.online
    modes = online.locations.training, online.values.training
    online.locations.eval()
    online.values.eval()
    try:
        for i in range(n_episodes):
            env, limit = _played_past_its_limit(agent.make_env_copy(), past_limit)
            obs, _ = env.reset(seed=seed + i)
            record = {"obs": [], "actions": [], "rewards": [], "q": []}
            while True:
                with torch.inference_mode():
                    action, q, _ = online.greedy(
                        torch.as_tensor(obs[None], dtype=torch.float32, device=agent.device)
                    )
                action = action[0].cpu().numpy()
                record["obs"].append(obs)
                record["actions"].append(action)
                record["q"].append(float(q[0]))
                obs, reward, terminated, truncated, _ = env.step(action)
                record["rewards"].append(float(reward))
                if terminated or truncated:
                    break
            env.close()
            episode = {k: np.asarray(v) for k, v in record.items()}
            steps = len(record["rewards"])
            episode["terminated"] = bool(terminated)
            episode["length"] = steps if limit is None else min(steps, limit)
            episode["extended"] = limit is not None and past_limit > 0
            episodes.append(episode)
    finally:
        online.locations.train(modes[0])
        online.values.train(modes[1])
    return episodes


def value_vs_returns(episodes: list[dict], gamma: float, max_missing: float = MAX_MISSING) -> dict:
    """The online Q of the greedy actions against the discounted returns actually collected.

    Steps within each episode's `length` (all of it when absent) are compared; of an episode cut by
    a time limit, the steps whose return misses more than max_missing of its weight (the rewards past
    the cut) are left out; nan where no step is left.

    Returns q_mean, mc_return_mean, q_bias (mean of Q - G over the kept steps), q_relative_bias
    (q_bias / mean |G|), q_start and mc_return_start (at each episode's first state, averaged).
    """
    steps = horizon(gamma, max_missing)
    qs, gs, q0, g0 = [], [], [], []
    for episode in episodes:
        g = discounted_returns(episode["rewards"], gamma)
        # step t misses gamma^(T - t) of its return: kept while T - t >= steps
        keep = len(g) if episode["terminated"] else max(len(g) - steps + 1, 0)
        keep = min(keep, episode.get("length", len(g)))
        qs.append(episode["q"][:keep])
        gs.append(g[:keep])
        if keep:
            q0.append(episode["q"][0])
            g0.append(g[0])
    q, g = np.concatenate(qs), np.concatenate(gs)
    if not len(q):
        nan = float("nan")
        return dict(q_mean=nan, mc_return_mean=nan, q_bias=nan, q_relative_bias=nan, q_start=nan,
                    mc_return_start=nan)  # fmt: skip
    bias = float(np.mean(q - g))
    return {
        "q_mean": float(q.mean()),
        "mc_return_mean": float(g.mean()),
        "q_bias": bias,
        "q_relative_bias": bias / max(float(np.abs(g).mean()), 1e-12),
        "q_start": float(np.mean(q0)),
        "mc_return_start": float(np.mean(g0)),
    }


STEPS_BEFORE = (100, 50, 20, 10, 1)
"""Where `before_termination` compares Q with the return: this many steps before each termination."""


def before_termination(episodes: list[dict], gamma: float, steps_before=STEPS_BEFORE) -> dict:
    """Does the agent see a termination (a fall) coming? Q of the greedy action against the discounted
    return collected, at the states k steps before the end of each episode that a termination ended
    within its time limit (k = 1: the last state, whose action ends the episode).

    A Q well above the return at k = 50 or 100 means the agent values as safe the states from which it
    then falls; a Q that drops with the return only in the last few steps, that it sees the fall too late.
    Episodes that fell are ones that went worse than the agent expected, so part of a gap Q - G here is
    the selection's: compare it with the gap over whole episodes (`value_vs_returns`).
    Returns terminations (the number of such episodes), steps_before, and per k over the episodes at
    least k steps long: the means q and mc_return, and gap_sd, the standard deviation of Q - G over
    them (nan where none is, or, for gap_sd, one).
    """
    # ended by a termination within the time limit (not one met while played on past it)
    ends = [
        e for e in episodes if e["terminated"] and len(e["rewards"]) == e.get("length", len(e["rewards"]))
    ]
    returns = [discounted_returns(e["rewards"], gamma) for e in ends]
    nan = float("nan")
    q, g, sd = [], [], []
    for k in steps_before:
        at = np.array([(e["q"][len(r) - k], r[len(r) - k]) for e, r in zip(ends, returns) if len(r) >= k])
        q.append(float(at[:, 0].mean()) if len(at) else nan)
        g.append(float(at[:, 1].mean()) if len(at) else nan)
        sd.append(float(np.std(at[:, 0] - at[:, 1], ddof=1)) if len(at) > 1 else nan)
    return {
        "terminations": len(ends),
        "steps_before": list(steps_before),
        "q": q,
        "mc_return": g,
        "gap_sd": sd,
    }


def centroid_stats(agent: Agent, obs: np.ndarray, actions: np.ndarray | None = None) -> dict:
    """How the centroids a_i(s) at states obs [B, obs_dim] cover the action box, and how often the
    greedy actions [B, A] (if given) sit on its bounds.

    centroid_spread: the standard deviation over the N centroids of each coordinate, in units of
    half the action range, averaged over states and dimensions (0.58 for centroids spread uniformly
    over the box, 0 when they all coincide). centroids_on_bounds, greedy_on_bounds: the share of
    coordinates within BOUND_TOLERANCE of the range from a bound.
    """
    low = torch.as_tensor(agent.action_low, device=agent.device)
    high = torch.as_tensor(agent.action_high, device=agent.device)
    locations = agent.online.locations
    mode = locations.training
    locations.eval()
    try:
        with torch.inference_mode():
            centroids = locations(torch.as_tensor(obs, dtype=torch.float32, device=agent.device))
    finally:
        locations.train(mode)
    half = (high - low) / 2
    spread = (centroids.std(dim=1, unbiased=False) / half).mean()

    def on_bounds(points: torch.Tensor) -> float:
        near = BOUND_TOLERANCE * (high - low)
        return float(((points - low <= near) | (high - points <= near)).float().mean())

    out = {"centroid_spread": float(spread), "centroids_on_bounds": on_bounds(centroids)}
    if actions is not None:
        out["greedy_on_bounds"] = on_bounds(
            torch.as_tensor(actions, dtype=torch.float32, device=agent.device)
        )
    return out


def update_stats(agent: Agent, batch_size: int | None = None, rng: np.random.Generator | None = None) -> dict:
    """The TD loss and the value and location modules' gradient norms on one batch drawn uniformly
    from agent.buffer by rng (not the agent's generator), in the modes of an update; the share of
    terminal transitions in the buffer and of rewards beyond the clip. Leaves the run as it was:
    no gradients written, torch's random state restored."""
    buffer, config = agent.buffer, agent.config
    size = len(buffer)
    if size == 0:
        raise ConfigError("update_stats needs transitions in the replay buffer")
    rng = np.random.default_rng(0) if rng is None else rng
    index = rng.integers(0, size, size=batch_size or config.batch_size)
    batch = buffer.gather(index)
    online, target = agent.online, agent.target
    modes = [m.training for m in (online.locations, online.values, target.locations, target.values)]
    devices = [agent.device] if agent.device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):
        online.train()
        target.locations.eval()
        target.values.train(config.noisy)
        try:
            loss, _ = agent.losses(*agent.batch_tensors(batch))
            value_params = list(online.values.parameters())
            location_params = list(online.locations.parameters())
            grads = torch.autograd.grad(loss, value_params + location_params, allow_unused=True)
        finally:
            for module, mode in zip(
                (online.locations, online.values, target.locations, target.values), modes
            ):
                module.train(mode)

    def norm(gs) -> float:
        return float(torch.sqrt(sum((g.double() ** 2).sum() for g in gs if g is not None)))

    rewards = buffer.rewards[:size]
    return {
        "td_loss": float(loss.detach()),
        "grad_norm_values": norm(grads[: len(value_params)]),
        "grad_norm_locations": norm(grads[len(value_params) :]),
        "terminal_share": float(buffer.terminated[:size].mean()),
        "clipped_reward_share": float((np.abs(rewards) > config.reward_clip).mean()),
        "max_abs_reward": float(np.abs(rewards).max()),
    }


def measure(
    agent: Agent,
    episodes: int = 5,
    max_missing: float = MAX_MISSING,
    rng: np.random.Generator | None = None,
    played: list[dict] | None = None,
) -> dict:
    """One row of DIAGNOSTIC_FIELDS for the agent as it is now (the update's quantities are nan
    while its replay buffer is empty, as after RBFDQN.load without the buffer).

    played: the greedy episodes to read, as `greedy_episodes(agent, episodes, past_limit=horizon(gamma,
    max_missing))` plays them (the default), for a caller that reads them again (`before_termination`)."""
    if played is None:
        played = greedy_episodes(agent, episodes, past_limit=horizon(agent.config.gamma, max_missing))
    if any(not e["extended"] and not e["terminated"] for e in played):
        warnings.warn(
            f"{agent.env_id}: its episodes end at a time limit that is not gym.make's TimeLimit wrapper, "
            "so they could not be played on past it: Q is compared with returns only at the steps "
            "far enough from the end (value_vs_returns)",
            stacklevel=2,
        )
    obs = np.concatenate([e["obs"][: e["length"]] for e in played])
    actions = np.concatenate([e["actions"][: e["length"]] for e in played])
    out = {
        "step": agent.num_timesteps,
        "episodes": episodes,
        "mean_return": float(np.mean([e["rewards"][: e["length"]].sum() for e in played])),
        "mean_length": float(np.mean([e["length"] for e in played])),
    }
    out |= value_vs_returns(played, agent.config.gamma, max_missing)
    out |= centroid_stats(agent, obs, actions)
    out |= update_stats(agent, rng=rng) if len(agent.buffer) else {}
    return {k: out.get(k, float("nan")) for k in DIAGNOSTIC_FIELDS}


class Diagnostics:
    """A training callback (`learn(callback=Diagnostics(path))`) that measures the diagnostics
    after every evaluation and appends a row to `rows` and, with a path, to that CSV file.

    episodes: greedy episodes per measurement; max_missing: see value_vs_returns; seed: of the
    batch generator (the run's own random streams are left alone); then: another callback to chain
    (its return value is passed on, so it may still stop training).
    """

    def __init__(
        self,
        path: str | os.PathLike | None = None,
        episodes: int = 5,
        max_missing: float = MAX_MISSING,
        seed: int = 0,
        then=None,
    ):
        if not isinstance(episodes, int) or episodes <= 0:
            raise ConfigError(f"episodes must be a positive integer, got {episodes!r}")
        if not 0 < max_missing < 1:
            raise ConfigError(f"max_missing must be a fraction between 0 and 1, got {max_missing!r}")
        self.path = None if path is None else Path(path)
        self.episodes, self.max_missing, self.then = episodes, max_missing, then
        self.rng = np.random.default_rng(seed)
        self.rows: list[dict] = []
        if self.path is not None:  # a resumed run: keep the rows measured before
            self.rows = [{k: int(v) if k in ("step", "episodes") else v for k, v in r.items()}
                         for r in read_csv(self.path)]  # fmt: skip

    def __call__(self, agent: Agent, row: dict):
        self.rows = [r for r in self.rows if r["step"] < row["step"]]  # a resume trims the logs too
        self.rows.append(measure(agent, self.episodes, self.max_missing, self.rng))
        if self.path is not None:
            write_csv(self.path, DIAGNOSTIC_FIELDS, self.rows)
        return None if self.then is None else self.then(agent, row)
