"""Rainbow RBF-DQN: a teaching library for value-based deep RL in continuous action spaces."""

import os

# Headless MuJoCo rendering must be chosen before mujoco is first imported; EGL works with Mesa's
# software driver. A user's own choice (osmesa, glfw) wins.
os.environ.setdefault("MUJOCO_GL", "egl")
if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    # Box2D and classic-control render through pygame/SDL; with no display, use SDL's dummy driver.
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

QUICK = os.environ.get("RBF_TUTORIAL_QUICK", "0").strip().lower() in ("1", "true", "yes")
"""True when RBF_TUTORIAL_QUICK=1: notebooks and examples switch to the `quick` scale."""

__version__ = "0.1.0"


def _point_mediapy_at_ffmpeg() -> None:
    # mediapy looks for ffmpeg on PATH only; imageio-ffmpeg ships a binary.
    try:
        import imageio_ffmpeg
        import mediapy
    except ImportError:
        return
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


_point_mediapy_at_ffmpeg()

from .agent import Agent
from .config import SCALES, Config
from .diagnostics import Diagnostics
from .envs import TASKS, make_env
from .errors import (
    CheckpointError,
    ClusterError,
    ConfigError,
    RBFTutorialError,
    RenderError,
    ReplayBufferError,
    RunDirectoryError,
    TrainingDiverged,
)
from .presets import preset
from .rbfdqn import RBFDQN
from .variants import VARIANTS

__all__ = [
    "QUICK",
    "RBFDQN",
    "SCALES",
    "TASKS",
    "VARIANTS",
    "Agent",
    "CheckpointError",
    "ClusterError",
    "Config",
    "ConfigError",
    "Diagnostics",
    "RBFTutorialError",
    "RenderError",
    "ReplayBufferError",
    "RunDirectoryError",
    "TrainingDiverged",
    "make_env",
    "preset",
]
