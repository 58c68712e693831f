"""The RBF-DQN agent: acting, one update, evaluation and its own state (DESIGN.md §2 to §4).

Every Rainbow component is a switch of one Config. The agent knows nothing of training loops, log
files or progress bars: `trainer.train` drives it through the public methods below, and
`rbf_tutorial.RBFDQN` adds `learn` on top. One environment step, as the trainer takes it:

    obs, _ = env.reset(seed=agent.begin_episode())
    action = agent.act(obs)                                   # the behaviour policy
    next_obs, reward, terminated, truncated, _ = env.step(action)
    agent.observe(obs, action, reward, next_obs, terminated, truncated)
    if agent.ready_to_update:
        loss = agent.update()                                 # one gradient step on a batch
"""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from .checkpoint import (
    CHECKPOINT_FORMAT,
    RESUME_HELP,
    buffer_path,
    read_buffer,
    read_checkpoint,
    write_buffer,
    write_checkpoint,
)
from .config import Config
from .envs import env_factory, env_identity, make_env
from .errors import CheckpointError, ConfigError, ReplayBufferError, TrainingDiverged
from .losses import quantile_huber_loss, td_loss
from .networks import RBFQNetwork, matmul_precision
from .nstep import NStepAccumulator
from .prioritized import PrioritizedReplay
from .replay import ReplayBuffer
from .schedules import annealed_beta, epsilon_at
from .targets import bootstrap_target


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """'auto' is CUDA when present, else the CPU."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        resolved = torch.device(device)
    except (RuntimeError, TypeError) as error:
        raise ConfigError(f"unknown device {device!r}: expected 'auto', 'cpu' or 'cuda[:N]'") from error
    if resolved.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device {device!r} asked for CUDA but none is available; use 'auto' or 'cpu'")
    return resolved


class Agent:
    """Rainbow RBF-DQN without a training loop: `act`, `observe`, `update`, `predict`, `evaluate`,
    `save`, `load`.

    config: every hyperparameter (a Config, e.g. from `preset`).
    env: a Gymnasium environment or an id (default config.task); its action space must be a finite
    Box and its observation space a flat Box.
    seed: seeds torch, the agent's numpy generator (exploration, replay sampling, episode seeds) and
    the evaluation environments.
    device: 'auto' (CUDA when present, else the CPU), 'cpu' or 'cuda[:N]'.
    """

    def __init__(
        self, config: Config, env: gym.Env | str | None = None, seed: int | None = None, device: str = "auto"
    ):
        if not isinstance(config, Config):
            raise ConfigError(f"config must be a rbf_tutorial.Config, got {type(config).__name__}")
        config.validate()
        self.config, self.seed = config, seed
        self.device = resolve_device(device)
        self.env = make_env(config.task if env is None else env)
        self.env_id, self.env_kwargs = env_identity(self.env, env, config.task)
        self._make_env_copy = env_factory(self.env, self.env_id, self.env_kwargs)
        self.obs_dim = int(self.env.observation_space.shape[0])
        self.action_low = self.env.action_space.low.astype(np.float32)
        self.action_high = self.env.action_space.high.astype(np.float32)
        self.action_dim = self.action_low.size

        if seed is not None:
            torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.online = RBFQNetwork(self.obs_dim, self.action_low, self.action_high, config).to(self.device)
        self.target = copy.deepcopy(self.online)
        self.target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(
            self.online.parameter_groups(config.lr, config.lr_location),
            **(dict(fused=True) if config.fused_adam else dict(foreach=False)),
        )
        if config.per:
            self.buffer = PrioritizedReplay(
                config.buffer_size, self.obs_dim, self.action_dim, self.rng, config.per_alpha, config.per_eps
            )
        else:
            self.buffer = ReplayBuffer(config.buffer_size, self.obs_dim, self.action_dim, self.rng)
        self.nstep = NStepAccumulator(config.n_step, config.gamma)
        self.num_timesteps = 0  # environment steps observed
        self.num_updates = 0
        self.num_episodes = 0  # episodes ended (terminated or truncated)
        self._online_params = list(self.online.parameters())
        self._target_params = list(self.target.parameters())
        # config.compile: the same functions, traced and fused by torch.compile on first use, each
        # one graph run under the matmul precision switch (DESIGN.md 8.28)
        self._losses, self._greedy_net = self.losses, self.online.greedy
        if config.compile:
            self._losses = _under_precision(torch.compile(self.losses), self.online.precision)
            self._greedy_net = _under_precision(torch.compile(self.online.greedy), self.online.precision)

    # ------------------------------------------------------------------ acting
    def _modes(self, locations_train: bool, values_train: bool) -> None:
        # Dropout (locations) is active only in updates; noise (values) also while exploring.
        self.online.locations.train(locations_train)
        self.online.values.train(values_train)

    def _greedy(self, obs: np.ndarray) -> np.ndarray:
        """obs [B, obs_dim] -> greedy actions [B, A] as numpy, in the current train/eval modes."""
        with torch.inference_mode():
            obs_t = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
            action, _, _ = self._greedy_net(obs_t)
        return action.cpu().numpy()

    @property
    def epsilon(self) -> float:
        """The exploration rate at the current step (0 with Gaussian exploration or none)."""
        config = self.config
        if config.exploration != "epsilon":
            return 0.0
        if config.epsilon_count == "episodes":  # the authors' code: 1 / episode ** (1 / exponent)
            return epsilon_at(self.num_episodes, 1, config.epsilon_exponent)
        return epsilon_at(self.num_timesteps, config.steps_per_episode, config.epsilon_exponent)

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """One action [A] for one observation [obs_dim].

        explore=True is the behaviour policy of training (DESIGN.md §4): noisy weights when
        config.noisy, then epsilon-greedy (a uniform action with probability `epsilon`), Gaussian
        noise clipped to the bounds, or nothing more (exploration 'none'). explore=False: the greedy
        centroid with the mean weights.
        """
        config = self.config
        if not explore:
            self._modes(False, False)
            return self._greedy(obs[None])[0]
        self._modes(False, config.noisy)
        if config.exploration == "epsilon":
            if self.rng.random() < self.epsilon:
                return self.rng.uniform(self.action_low, self.action_high).astype(np.float32)
            return self._greedy(obs[None])[0]
        if config.exploration == "none":
            return self._greedy(obs[None])[0]
        noise = self.rng.normal(0.0, config.gaussian_sigma, self.action_dim) * (
            (self.action_high - self.action_low) / 2
        )
        greedy = self._greedy(obs[None])[0]
        return np.clip(greedy + noise, self.action_low, self.action_high).astype(np.float32)

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """(action(s) inside the bounds, None) for obs [obs_dim] or [B, obs_dim], as
        stable-baselines3 returns them (the second item is its recurrent state; RBF-DQN has none).

        deterministic: the greedy centroid with mean weights; otherwise the training behaviour
        (`act` with explore=True at the current step).
        """
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"obs must have shape [{self.obs_dim}] or [B, {self.obs_dim}], got {obs.shape}")
        batch = obs[None] if obs.ndim == 1 else obs
        if deterministic:
            self._modes(False, False)
            actions = self._greedy(batch)
        else:
            actions = np.stack([self.act(o) for o in batch])
        return (actions[0] if obs.ndim == 1 else actions), None

    # ------------------------------------------------------------------ learning
    def begin_episode(self) -> int:
        """Start a training episode: clears the n-step window; returns the seed for env.reset, drawn
        from the agent's generator so that a resumed run replays the same episodes."""
        self.nstep.reset()
        return int(self.rng.integers(2**31 - 1))

    def observe(self, obs, action, reward: float, next_obs, terminated: bool, truncated: bool) -> None:
        """Record one environment step: through the n-step window into the replay buffer; counts
        the step (and the episode when it ended)."""
        for t in self.nstep.push(obs, action, float(reward), next_obs, bool(terminated), bool(truncated)):
            self.buffer.add(t.obs, t.action, t.reward, t.next_obs, t.terminated, t.steps)
        self.num_timesteps += 1
        if terminated or truncated:
            self.num_episodes += 1

    def updates_due(self, episode_ended: bool) -> int:
        """How many updates the schedule asks for after the step just observed: updates_per_step
        after every step ('step'), or updates_per_episode after an episode's last step ('episode');
        0 until the buffer is ready."""
        config = self.config
        if not self.ready_to_update:
            return 0
        if config.update_schedule == "episode":
            return config.updates_per_episode if episode_ended else 0
        return config.updates_per_step

    @property
    def ready_to_update(self) -> bool:
        """True once the buffer holds a batch and config.learning_starts transitions."""
        return len(self.buffer) >= max(self.config.batch_size, self.config.learning_starts)

    def batch_tensors(self, batch) -> tuple[torch.Tensor, ...]:
        """A sampled Batch as tensors on the device: (obs, actions, rewards clipped to +-reward_clip,
        next_obs, discounts gamma^k (1 - terminated))."""
        config, device = self.config, self.device
        obs = torch.as_tensor(batch.obs, device=device)
        actions = torch.as_tensor(batch.actions, device=device)
        next_obs = torch.as_tensor(batch.next_obs, device=device)
        rewards = torch.as_tensor(batch.rewards, device=device).clamp(-config.reward_clip, config.reward_clip)
        discounts = config.gamma ** batch.steps.astype(np.float32) * (1.0 - batch.terminated)
        return obs, actions, rewards, next_obs, torch.as_tensor(discounts, device=device)

    def losses(
        self,
        obs: torch.Tensor,
        actions: torch.Tensor,
        rewards: torch.Tensor,
        next_obs: torch.Tensor,
        discounts: torch.Tensor,
        weights: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The loss of one batch (batch_tensors' order; weights: PER's importance weights [B] or
        None) and the new priorities [B] (detached): the part of `update` that torch.compile fuses
        when config.compile. The networks' train/eval modes are the caller's (see `update`)."""
        config = self.config
        target = bootstrap_target(self.online, self.target, next_obs, rewards, discounts, config.double)
        pred = self.online.q(obs, actions.unsqueeze(1)).squeeze(1)  # [B] or [B, Q]
        if config.distributional:
            per_sample = quantile_huber_loss(pred, target, config.kappa, reduction=config.quantile_reduction)
            priorities = per_sample
        else:
            per_sample = td_loss(pred, target, config.td_loss)
            priorities = (target - pred).abs()
        loss = per_sample.mean() if weights is None else (per_sample * weights).mean()
        return loss, priorities.detach()

    def update(self) -> torch.Tensor:
        """One gradient step on a sampled batch; returns the loss as a 0-d tensor (no host sync).

        TrainingDiverged if prioritized replay's new priorities are not finite.
        """
        config = self.config
        if config.per:
            beta = annealed_beta(
                self.num_timesteps, config.total_steps, config.per_beta_start, config.per_beta_end
            )
            batch = self.buffer.sample(config.batch_size, beta)
        else:
            batch = self.buffer.sample(config.batch_size)
        obs, actions, rewards, next_obs, discounts = self.batch_tensors(batch)
        use_weights = config.per and config.per_weights  # False: the authors' code (DESIGN.md 8.9)
        weights = torch.as_tensor(batch.weights, device=self.device) if use_weights else None
        self.online.train()
        self.target.locations.eval()  # no dropout in the target's centroids
        self.target.values.train(config.noisy)  # the target's values are noisy too (DESIGN.md 8.12)
        loss, priorities = self._losses(obs, actions, rewards, next_obs, discounts, weights)

        self.optimizer.zero_grad(set_to_none=True)
        # the backward pass in the configured precision too (the modules' forwards set it themselves)
        with matmul_precision(self.online.precision):
            loss.backward()
        if config.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(self.online.values.parameters(), config.grad_clip)
            torch.nn.utils.clip_grad_norm_(self.online.locations.parameters(), config.grad_clip)
        self.optimizer.step()
        with torch.no_grad():  # Polyak averaging, fused over all parameters, in place
            torch._foreach_lerp_(self._target_params, self._online_params, config.tau)
        if config.per:
            priorities = priorities.cpu().numpy()
            if not np.all(np.isfinite(priorities)):
                raise TrainingDiverged(f"non-finite loss in update {self.num_updates + 1}")
            self.buffer.update_priorities(batch.indices, priorities)
        if config.noisy:
            self.online.reset_noise()
            self.target.reset_noise()
        self.num_updates += 1
        return loss.detach()

    # ------------------------------------------------------------------ evaluation
    def make_env_copy(self) -> gym.Env:
        """A fresh copy of the training environment (remade from its id, or a deep copy of an
        unregistered one taken when the agent was made)."""
        return self._make_env_copy()

    def make_eval_env(self, n: int) -> gym.vector.VectorEnv:
        """n fresh copies of the training environment as one vector environment."""
        return gym.vector.SyncVectorEnv([self.make_env_copy for _ in range(n)])

    def evaluate(self, n_episodes: int = 10, seed: int | None = None) -> np.ndarray:
        """Undiscounted returns [n_episodes] of greedy episodes, run as one vector of environments
        (one forward pass per time step for all of them), separate from the training environment.

        seed: of the first episode (episode i uses seed + i); default 10_000 + 1_000 * agent seed.
        """
        if not isinstance(n_episodes, int) or n_episodes <= 0:
            raise ConfigError(f"n_episodes must be a positive integer, got {n_episodes!r}")
        seed = (10_000 + 1_000 * (self.seed or 0)) if seed is None else seed
        envs = self.make_eval_env(n_episodes)
        try:
            obs, _ = envs.reset(seed=[seed + i for i in range(n_episodes)])
            returns = np.zeros(n_episodes)
            running = np.ones(n_episodes, dtype=bool)
            self._modes(False, False)
            while running.any():
                obs, reward, terminated, truncated, _ = envs.step(self._greedy(obs))
                returns += reward * running
                running &= ~(terminated | truncated)
        finally:
            envs.close()
        return returns

    # ------------------------------------------------------------------ state and checkpoints
    def state_dict(self, policy_only: bool = False) -> dict:
        """Everything but the replay buffer: config, environment, networks, optimiser, counters, RNGs.

        policy_only: without the target network and the optimiser's moments (about a quarter of the
        size), for shipping an agent to play; it loads and plays as the full state does, but training
        on from it starts a fresh optimiser with the target network copied from the online one."""
        state = {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_dict(),
            "env_id": self.env_id,
            "env_kwargs": self.env_kwargs,
            "obs_dim": self.obs_dim,
            "action_low": self.action_low.tolist(),
            "action_high": self.action_high.tolist(),
            "seed": self.seed,
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "counters": {
                "timesteps": self.num_timesteps,
                "updates": self.num_updates,
                "episodes": self.num_episodes,
            },
            "rng": {"numpy": _plain_ints(self.rng.bit_generator.state), "torch": torch.get_rng_state()},
        }
        if policy_only:
            del state["target"], state["optimizer"]
            state["policy_only"] = True
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict() (not the replay buffer: see load_buffer)."""
        if (
            state["obs_dim"] != self.obs_dim
            or state["action_low"] != self.action_low.tolist()
            or state["action_high"] != self.action_high.tolist()
        ):
            raise CheckpointError(
                f"checkpoint was made for observations of size {state['obs_dim']} and actions in "
                f"[{state['action_low']}, {state['action_high']}], but this environment has "
                f"{self.obs_dim} and [{self.action_low.tolist()}, {self.action_high.tolist()}]"
            )
        try:
            self.online.load_state_dict(state["online"])
            if state.get("policy_only"):  # save(policy_only=True): the target starts as the online net
                self.target.load_state_dict(state["online"])
                self.optimizer.state.clear()  # and the optimiser afresh, as in a new agent
            else:
                self.target.load_state_dict(state["target"])
                self.optimizer.load_state_dict(state["optimizer"])
        except (RuntimeError, ValueError, KeyError) as error:
            raise CheckpointError(f"checkpoint does not match this network: {error}") from None
        counters = state["counters"]
        self.num_timesteps, self.num_updates = counters["timesteps"], counters["updates"]
        self.num_episodes = counters["episodes"]
        self.rng.bit_generator.state = state["rng"]["numpy"]
        torch.set_rng_state(state["rng"]["torch"])

    def save(
        self,
        path: str | os.PathLike,
        include_buffer: bool = False,
        extra: Any = None,
        policy_only: bool = False,
    ) -> Path:
        """Write a checkpoint atomically; with include_buffer, the replay buffer beside it
        (path.buffer.npz, stamped with the step). extra: plain data stored with it (the trainer
        keeps its clock there). policy_only: the small file to ship (see state_dict); not with
        include_buffer, since a run resumes only from a full checkpoint."""
        if policy_only and include_buffer:
            raise ValueError(
                "policy_only=True writes a checkpoint to play, not to resume: save the replay buffer "
                "with a full checkpoint (policy_only=False)"
            )
        state = self.state_dict(policy_only=policy_only)
        if extra is not None:
            state["extra"] = extra
        buffer = (self.buffer.state_dict(), self.num_timesteps) if include_buffer else None
        return write_checkpoint(path, state, buffer)

    def save_buffer(self, path: str | os.PathLike) -> Path:
        """The replay buffer as .npz, stamped with the step count it belongs to."""
        return write_buffer(path, self.buffer.state_dict(), self.num_timesteps)

    def load_buffer(self, path: str | os.PathLike) -> None:
        """Fill the replay buffer from save_buffer's file; ReplayBufferError (naming the file and
        what to do) if it is missing, truncated, foreign or from another step than the agent."""
        arrays, timesteps = read_buffer(path, set(self.buffer.STATE_KEYS))
        if timesteps is not None and timesteps != self.num_timesteps:
            raise ReplayBufferError(
                f"the replay buffer {path} was saved at step {timesteps}, but the checkpoint is at "
                f"step {self.num_timesteps} (a run killed between writing the two?); {RESUME_HELP}"
            )
        try:
            self.buffer.load_state_dict(arrays)
        except (ValueError, KeyError, IndexError) as error:
            raise ReplayBufferError(
                f"{path} does not fit this agent's replay buffer ({error}); {RESUME_HELP}"
            ) from None

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        env: gym.Env | str | None = None,
        device: str = "auto",
        load_buffer: bool = False,
    ):
        """Rebuild an agent from a checkpoint (and its replay buffer, saved beside it, when asked)."""
        path = Path(path)
        state = read_checkpoint(path)
        try:
            config = Config.from_dict(dict(state["config"]))
        except (TypeError, ValueError) as error:
            raise CheckpointError(f"{path} holds an incompatible config: {error}") from None
        if env is None:
            env_kwargs = state.get("env_kwargs") or {}
            env = make_env(state["env_id"], **env_kwargs) if env_kwargs else state["env_id"]
        agent = cls(config, env, seed=state["seed"], device=device)
        agent.load_state_dict(state)
        if load_buffer:
            agent.load_buffer(buffer_path(path))
        return agent


def _under_precision(function, precision: str):
    """function called with the matmul precision switch set around it (for compiled graphs)."""

    def call(*args, **kwargs):
        with matmul_precision(precision):
            return function(*args, **kwargs)

    return call


def _plain_ints(value):
    """numpy's generator state with plain ints (weights-only loading accepts them)."""
    if isinstance(value, dict):
        return {k: _plain_ints(v) for k, v in value.items()}
    if isinstance(value, np.integer):
        return int(value)
    return value
