"""Making and checking Gymnasium environments for RBF-DQN: finite Box actions, flat Box observations."""

from __future__ import annotations

import copy
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from .errors import ConfigError

TASKS = (
    "Pendulum-v1",
    "LunarLanderContinuous-v3",
    "BipedalWalker-v3",
    "Hopper-v5",
    "HalfCheetah-v5",
    "Ant-v5",
    "Humanoid-v5",
)
"""The paper's seven tasks under today's Gymnasium ids."""


def _make(task: str, **kwargs) -> gym.Env:
    try:
        return gym.make(task, **kwargs)
    except gym.error.Error as error:  # unknown id, missing dependency, bad version
        raise ConfigError(
            f"cannot make environment {task!r}: {error}. The paper's tasks are {TASKS}; "
            "any Gymnasium id with a finite Box action space works."
        ) from None


def check_env(env: gym.Env) -> None:
    """Raise ValueError unless env has a finite Box action space and a flat Box observation space."""
    name = env.spec.id if env.spec is not None else type(env).__name__
    act, obs = env.action_space, env.observation_space
    if not isinstance(act, gym.spaces.Box):
        raise ConfigError(
            f"{name}: RBF-DQN needs a continuous Box action space, got {act}. "
            "Discrete and multi-discrete spaces are not supported."
        )
    if len(act.shape) != 1 or not (np.all(np.isfinite(act.low)) and np.all(np.isfinite(act.high))):
        raise ConfigError(
            f"{name}: the action space must be a 1-D Box with finite bounds, got {act}. "
            "Wrap the environment to rescale unbounded actions onto a finite box."
        )
    if not np.all(act.high > act.low):
        raise ConfigError(f"{name}: the action space needs high > low on every dimension, got {act}")
    if not isinstance(obs, gym.spaces.Box) or len(obs.shape) != 1:
        raise ConfigError(
            f"{name}: the observation space must be a flat 1-D Box, got {obs}. Use "
            "gymnasium.wrappers.FlattenObservation for dict or image observations."
        )


def make_env(task: str | gym.Env, render_mode: str | None = None, **kwargs) -> gym.Env:
    """A checked environment from an id (or an existing env, checked and returned as is)."""
    if isinstance(task, gym.Env):
        env = task
    else:
        if not isinstance(task, str):
            raise ConfigError(f"env must be a Gymnasium id or a gymnasium.Env, got {type(task).__name__}")
        if render_mode is not None:  # not passed otherwise: some environments take no render_mode
            kwargs["render_mode"] = render_mode
        env = _make(task, **kwargs)
    try:
        check_env(env)
    except ValueError:
        env.close()
        raise
    return env


def env_identity(env: gym.Env, given: gym.Env | str | None, task: str) -> tuple[str, dict]:
    """(id, kwargs) that remake `env`: the id as given when it was one (make_env knows its aliases),
    else the env's registered id and its plain keyword arguments; `task` for an unregistered env."""
    if isinstance(given, str) or given is None:
        return (task if given is None else given), {}
    if env.spec is None:
        return task, {}
    kwargs = {k: v for k, v in env.spec.kwargs.items() if isinstance(v, (bool, int, float, str))}
    return env.spec.id, kwargs


def env_factory(env: gym.Env, env_id: str, env_kwargs: dict) -> Callable[[], gym.Env]:
    """A function making fresh copies of `env`: from its id, or deep copies of an unregistered env
    (taken now, before training changes its state)."""
    if env.spec is None:
        template = copy.deepcopy(env)
        return lambda: copy.deepcopy(template)
    return lambda: make_env(env_id, **env_kwargs)
