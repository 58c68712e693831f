"""The RBF-DQN agent: every Rainbow component as a switch of one Config (SPEC §2, §3)."""

from __future__ import annotations

import copy
import os
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from .config import Config
from .envs import make_env
from .losses import quantile_huber_loss, td_loss
from .networks import RBFQNetwork
from .nstep import NStepAccumulator
from .prioritized import PrioritizedReplay, annealed_beta
from .replay import ReplayBuffer
from .targets import bootstrap_target

CHECKPOINT_FORMAT = 1


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt, truncated or made for another setup."""


class TrainingDiverged(RuntimeError):
    """The loss became NaN or infinite: training stopped, the last good checkpoint is kept."""


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """'auto' is CUDA when present, else the CPU."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        resolved = torch.device(device)
    except (RuntimeError, TypeError) as error:
        raise ValueError(f"unknown device {device!r}: expected 'auto', 'cpu' or 'cuda[:N]'") from error
    if resolved.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} asked for CUDA but none is available; use 'auto' or 'cpu'")
    return resolved


def epsilon_at(step: int, steps_per_episode: int, exponent: float) -> float:
    """SPEC §3: eps = min(1, (step / spe) ** (-1 / exponent))."""
    if step <= 0:
        return 1.0
    return min(1.0, (step / steps_per_episode) ** (-1.0 / exponent))


class RBFDQN:
    """Rainbow RBF-DQN. `RBFDQN(config, env)`, then `learn`, `predict`, `evaluate`, `save`, `load`.

    env: a Gymnasium environment or an id (default: config.task); its action space must be a
    finite Box and its observation space a flat Box.
    """

    def __init__(
        self, config: Config, env: gym.Env | str | None = None, seed: int | None = None, device: str = "auto"
    ):
        if not isinstance(config, Config):
            raise ValueError(f"config must be a rbf_tutorial.Config, got {type(config).__name__}")
        config.validate()
        self.config, self.seed = config, seed
        self.device = resolve_device(device)
        self.env = make_env(config.task if env is None else env)
        if self.env.spec is None:  # an unregistered env: evaluation runs on copies of it
            self._env_template = copy.deepcopy(self.env)
        if isinstance(env, str) or env is None:  # keep the id as given: make_env knows its aliases
            self.env_id, self.env_kwargs = config.task if env is None else env, {}
        else:
            self.env_id = self.env.spec.id if self.env.spec is not None else config.task
            self.env_kwargs = {
                k: v
                for k, v in (self.env.spec.kwargs if self.env.spec else {}).items()
                if isinstance(v, (bool, int, float, str))
            }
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
            self.online.parameter_groups(config.lr, config.lr_location), fused=True
        )  # one fused kernel over all parameters
        buffer_cls = PrioritizedReplay if config.per else ReplayBuffer
        kwargs = dict(alpha=config.per_alpha, eps=config.per_eps) if config.per else {}
        self.buffer = buffer_cls(config.buffer_size, self.obs_dim, self.action_dim, self.rng, **kwargs)
        self.nstep = NStepAccumulator(config.n_step, config.gamma)
        self.num_timesteps = 0
        self.num_updates = 0
        self.num_episodes = 0
        self.elapsed_seconds = 0.0  # training wall-clock, carried across resumes
        self.eval_seconds = 0.0  # the part of it spent in evaluations
        self._online_params = list(self.online.parameters())
        self._target_params = list(self.target.parameters())

    # ------------------------------------------------------------------ acting
    def _modes(self, locations_train: bool, values_train: bool) -> None:
        # Dropout (locations) is active only in updates; noise (values) also while exploring.
        self.online.locations.train(locations_train)
        self.online.values.train(values_train)

    def _greedy(self, obs: np.ndarray) -> np.ndarray:
        """obs [B, obs_dim] -> greedy actions [B, A] as numpy."""
        with torch.inference_mode():
            obs_t = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
            action, _, _ = self.online.greedy(obs_t)
        return action.cpu().numpy()

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Action(s) inside the bounds for obs [obs_dim] or [B, obs_dim].

        deterministic: the greedy centroid with mean weights; otherwise the training behaviour
        (noisy weights and the exploration schedule at the current step).
        """
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"obs must have shape [{self.obs_dim}] or [B, {self.obs_dim}], got {obs.shape}")
        batch = obs[None] if single else obs
        if deterministic:
            self._modes(False, False)
            actions = self._greedy(batch)
        else:
            actions = np.stack([self._explore(o) for o in batch])
        return actions[0] if single else actions

    def _explore(self, obs: np.ndarray) -> np.ndarray:
        """The behaviour policy for one observation (SPEC §3)."""
        config = self.config
        self._modes(False, config.noisy)
        if config.exploration == "epsilon":
            if self.rng.random() < self.epsilon:
                return self.rng.uniform(self.action_low, self.action_high).astype(np.float32)
            return self._greedy(obs[None])[0]
        noise = (
            self.rng.normal(0.0, config.gaussian_sigma, self.action_dim)
            * (self.action_high - self.action_low)
            / 2
        )
        return np.clip(self._greedy(obs[None])[0] + noise, self.action_low, self.action_high).astype(
            np.float32
        )

    @property
    def epsilon(self) -> float:
        if self.config.exploration != "epsilon":
            return 0.0
        return epsilon_at(self.num_timesteps, self.config.steps_per_episode, self.config.epsilon_exponent)

    # ------------------------------------------------------------------ learning
    def store(self, obs, action, reward: float, next_obs, terminated: bool, truncated: bool) -> None:
        """Pass one environment step through the n-step accumulator into the buffer."""
        for t in self.nstep.push(obs, action, reward, next_obs, terminated, truncated):
            self.buffer.add(t.obs, t.action, t.reward, t.next_obs, t.terminated, t.steps)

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

    def update(self) -> torch.Tensor:
        """One gradient step on a sampled batch; returns the loss as a 0-d tensor (no host sync)."""
        config = self.config
        if config.per:
            beta = annealed_beta(
                self.num_timesteps, config.total_steps, config.per_beta_start, config.per_beta_end
            )
            batch = self.buffer.sample(config.batch_size, beta)
        else:
            batch = self.buffer.sample(config.batch_size)
        obs, actions, rewards, next_obs, discounts = self.batch_tensors(batch)

        self.online.train()
        self.target.locations.eval()
        self.target.values.train(config.noisy)
        target = bootstrap_target(self.online, self.target, next_obs, rewards, discounts, config.double)
        pred = self.online.q(obs, actions.unsqueeze(1)).squeeze(1)  # [B] or [B, Q]
        if config.distributional:
            per_sample = quantile_huber_loss(pred, target, config.kappa, reduction=config.quantile_reduction)
            priorities = per_sample
        else:
            per_sample = td_loss(pred, target, config.td_loss)
            priorities = (target - pred).abs()
        if config.per:
            loss = (per_sample * torch.as_tensor(batch.weights, device=self.device)).mean()
        else:
            loss = per_sample.mean()

        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if config.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(self.online.values.parameters(), config.grad_clip)
            torch.nn.utils.clip_grad_norm_(self.online.locations.parameters(), config.grad_clip)
        self.optimizer.step()
        with torch.no_grad():  # Polyak averaging, fused over all parameters, in place
            torch._foreach_lerp_(self._target_params, self._online_params, config.tau)
        if config.per:
            priorities = priorities.detach().cpu().numpy()
            if not np.all(np.isfinite(priorities)):
                raise TrainingDiverged(f"non-finite loss in update {self.num_updates + 1}")
            self.buffer.update_priorities(batch.indices, priorities)
        if config.noisy:
            self.online.reset_noise()
            self.target.reset_noise()
        self.num_updates += 1
        return loss.detach()

    def learn(
        self,
        total_steps: int | None = None,
        callback: Callable | None = None,
        run_dir: str | os.PathLike | None = None,
        progress_bar: bool = True,
        resume: bool = False,
    ) -> RBFDQN:
        """Train until num_timesteps reaches total_steps (default config.total_steps).

        callback(agent, info) is called after every evaluation; returning False stops training.
        run_dir: where the config, CSV logs and checkpoints go (None: nothing is written).
        """
        from .trainer import train

        train(
            self,
            total_steps or self.config.total_steps,
            callback=callback,
            run_dir=run_dir,
            progress_bar=progress_bar,
            resume=resume,
        )
        return self

    # ------------------------------------------------------------------ evaluation
    def make_eval_env(self, n: int) -> gym.vector.VectorEnv:
        """n fresh copies of the training environment (from its id, or copies of an unregistered one)."""
        if self.env.spec is None:
            env_fns = [lambda: copy.deepcopy(self._env_template) for _ in range(n)]
        else:
            env_fns = [lambda: make_env(self.env_id, **self.env_kwargs) for _ in range(n)]
        return gym.vector.SyncVectorEnv(env_fns)

    def evaluate(self, n_episodes: int = 10, seed: int | None = None) -> np.ndarray:
        """Undiscounted returns [n_episodes] of greedy episodes, run as one vector of environments
        (one forward pass per time step for all of them), on environments separate from training."""
        if not isinstance(n_episodes, int) or n_episodes <= 0:
            raise ValueError(f"n_episodes must be a positive integer, got {n_episodes!r}")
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

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        return {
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
                "elapsed_seconds": self.elapsed_seconds,
                "eval_seconds": self.eval_seconds,
            },
            "rng": {"numpy": _jsonable(self.rng.bit_generator.state), "torch": torch.get_rng_state()},
        }

    def save(self, path: str | os.PathLike, include_buffer: bool = False) -> Path:
        """Write a checkpoint atomically (and the replay buffer beside it as .npz when asked)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        torch.save(self.state_dict(), tmp)
        os.replace(tmp, path)
        if include_buffer:
            buffer_path = path.with_suffix(".buffer.npz")
            tmp = buffer_path.with_name(buffer_path.name + ".tmp.npz")
            state = self.buffer.state_dict()
            np.savez(tmp, **{k: np.asarray(v) for k, v in state.items()})
            os.replace(tmp, buffer_path)
        return path

    @staticmethod
    def read_checkpoint(path: str | os.PathLike) -> dict:
        """Load a checkpoint with weights-only deserialisation; CheckpointError if unusable."""
        path = Path(path)
        if not path.is_file():
            raise CheckpointError(f"no checkpoint at {path}")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as error:  # truncated zip, garbage bytes, a pickle with arbitrary objects
            raise CheckpointError(
                f"{path} is not a readable RBF-DQN checkpoint (corrupt, truncated, or "
                f"not written by RBFDQN.save): {type(error).__name__}: "
                f"{str(error).splitlines()[0] if str(error) else ''}"
            ) from None
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise CheckpointError(f"{path} is not an RBF-DQN checkpoint of format {CHECKPOINT_FORMAT}")
        return state

    def load_state_dict(self, state: dict, buffer_path: Path | None = None) -> None:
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
            self.target.load_state_dict(state["target"])
            self.optimizer.load_state_dict(state["optimizer"])
        except (RuntimeError, ValueError, KeyError) as error:
            raise CheckpointError(f"checkpoint does not match this network: {error}") from None
        counters = state["counters"]
        self.num_timesteps, self.num_updates = counters["timesteps"], counters["updates"]
        self.num_episodes = counters["episodes"]
        self.elapsed_seconds = float(counters["elapsed_seconds"])
        self.eval_seconds = float(counters.get("eval_seconds", 0.0))  # older checkpoints lack it
        self.rng.bit_generator.state = state["rng"]["numpy"]
        torch.set_rng_state(state["rng"]["torch"])
        if buffer_path is not None and buffer_path.is_file():
            with np.load(buffer_path, allow_pickle=False) as data:
                self.buffer.load_state_dict({k: data[k] for k in data.files})

    @classmethod
    def load(cls, path: str | os.PathLike, env: gym.Env | str | None = None, device: str = "auto") -> RBFDQN:
        """Rebuild an agent from a checkpoint (the replay buffer too if saved beside it)."""
        path = Path(path)
        state = cls.read_checkpoint(path)
        try:
            config = Config.from_dict(dict(state["config"]))
        except (TypeError, ValueError) as error:
            raise CheckpointError(f"{path} holds an incompatible config: {error}") from None
        if env is None:
            env = (
                make_env(state["env_id"], **state.get("env_kwargs", {}))
                if state.get("env_kwargs")
                else state["env_id"]
            )
        agent = cls(config, env, seed=state["seed"], device=device)
        agent.load_state_dict(state, path.with_suffix(".buffer.npz"))
        return agent


def _jsonable(value):
    """numpy's generator state with plain ints (weights-only loading accepts them)."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (np.integer,)):
        return int(value)
    return value
