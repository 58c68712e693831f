"""Rollout videos from `rgb_array` frames, headless, written and shown with mediapy."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

from .envs import make_env
from .errors import RenderError

RENDER_HELP = (
    "No OpenGL backend could render. MuJoCo needs MUJOCO_GL=egl (Mesa's EGL: apt-get install "
    "libegl1 libgl1-mesa-dri) or MUJOCO_GL=osmesa (apt-get install libosmesa6), set before mujoco "
    "is first imported; Box2D tasks need pygame (pip install 'gymnasium[box2d]')."
)


def fast_mujoco_rendering(env: gym.Env) -> None:
    """Turn off shadows and reflections of a MuJoCo env's off-screen renderer.

    In software GL they cost most of the frame time (measured here: 0.21 s a frame with them,
    0.024 s without, Hopper at 320x240). Other environments are left alone.
    """
    renderer = getattr(env.unwrapped, "mujoco_renderer", None)
    if renderer is None:
        return
    import mujoco

    # Gymnasium exposes no public handle on the off-screen scene; _get_viewer creates it once.
    viewer = renderer._get_viewer(env.unwrapped.render_mode)
    viewer.scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    viewer.scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0


def make_render_env(
    task: str, width: int = 320, height: int = 240, fast: bool = True, **env_kwargs
) -> gym.Env:
    """An `rgb_array` environment for rollouts (MuJoCo tasks at width x height, shadows off)."""
    size = dict(env_kwargs)
    try:
        entry_point = str(gym.spec(task).entry_point)
    except gym.error.Error:
        entry_point = ""  # unknown ids get make_env's error below
    if "mujoco" in entry_point:
        size.update(width=width, height=height)
    try:
        env = make_env(task, render_mode="rgb_array", **size)
        if fast:
            fast_mujoco_rendering(env)
    except (ImportError, RuntimeError, AttributeError) as error:
        raise RenderError(
            f"{RENDER_HELP} (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}; the error was: {error})"
        ) from error
    return env


def rollout_frames(
    env: gym.Env,
    policy: Callable[[np.ndarray], np.ndarray] | None = None,
    max_steps: int = 1000,
    seed: int | None = None,
) -> tuple[list[np.ndarray], float]:
    """Run one episode, rendering every step. policy(obs) -> action; None acts at random.

    Returns (frames [T] of [H, W, 3] uint8, undiscounted return).
    """
    obs, _ = env.reset(seed=seed)
    if seed is not None:
        env.action_space.seed(seed)
    frames, total = [env.render()], 0.0
    for _ in range(max_steps):
        action = env.action_space.sample() if policy is None else policy(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        frames.append(env.render())
        if terminated or truncated:
            break
    if frames[0] is None:
        raise RenderError(
            f"the environment returned no frames: was it made with render_mode='rgb_array'? {RENDER_HELP}"
        )
    return frames, total


def env_fps(env: gym.Env, default: int = 30) -> int:
    return int(env.metadata.get("render_fps") or default)


def write_video(path: str | Path, frames: list[np.ndarray], fps: int = 30) -> Path:
    """Write frames to an .mp4 (or .gif) with mediapy; returns the path."""
    import mediapy

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mediapy.write_video(str(path), frames, fps=fps)
    return path


def show_video(frames: list[np.ndarray], fps: int = 30, **kwargs) -> None:
    """Show frames inline in a notebook."""
    import mediapy

    mediapy.show_video(frames, fps=fps, **kwargs)


def check_renderer(task: str = "Hopper-v5") -> np.ndarray:
    """Render one frame of `task`, or raise RenderError (a RuntimeError) saying what to install.

    Returns the frame [H, W, 3]."""
    env = make_render_env(task)
    try:
        env.reset(seed=0)
        frame = env.render()
    except Exception as error:  # GL failures surface as many exception types
        raise RenderError(f"{RENDER_HELP} (the error was: {error!r})") from error
    finally:
        env.close()
    if frame is None or frame.ndim != 3 or frame.max() == frame.min():
        raise RenderError(f"rendering {task} gave an empty frame. {RENDER_HELP}")
    return frame


def can_render(env: gym.Env) -> bool:
    """Whether env's kind renders rgb_array frames (custom environments may not)."""
    return "rgb_array" in (env.metadata.get("render_modes") or [])


def render_rollout(
    agent, path: str | os.PathLike, seed: int = 0, max_steps: int = 1000
) -> tuple[Path, float, int]:
    """A greedy rollout of an agent (anything with env_id, env_kwargs and predict) on its task,
    written to a video with mediapy: (path, return, frames)."""
    env = make_render_env(agent.env_id, **agent.env_kwargs)
    try:
        frames, total = rollout_frames(
            env, lambda obs: agent.predict(obs, deterministic=True)[0], max_steps=max_steps, seed=seed
        )
        write_video(path, frames, fps=env_fps(env))
    finally:
        env.close()
    return Path(path), total, len(frames)
