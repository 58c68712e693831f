"""The errors the package raises on purpose. The CLI prints these as one line; anything else is a bug
and keeps its traceback.

Each subclasses the built-in error it refines, so `except ValueError` keeps working.
"""

from __future__ import annotations


class RBFTutorialError(Exception):
    """Base class: an error with a message that says what was wrong and what is accepted."""


class ConfigError(RBFTutorialError, ValueError):
    """Bad input: a config field, a task, variant or scale name, a device, an environment."""


class CheckpointError(RBFTutorialError, ValueError):
    """A checkpoint that is missing, corrupt, truncated or made for another setup."""


class ReplayBufferError(CheckpointError):
    """A replay-buffer file beside a checkpoint that is missing, truncated or foreign."""


class RunDirectoryError(RBFTutorialError, ValueError):
    """A run directory that cannot be used as asked (it already holds a run, or holds none)."""


class ClusterError(RBFTutorialError, RuntimeError):
    """A Ray cluster that cannot be reached (the message says what to check)."""


class RenderError(RBFTutorialError, RuntimeError):
    """No OpenGL backend could render (the message says what to install)."""


class TrainingDiverged(RBFTutorialError, RuntimeError):
    """The loss became NaN or infinite: training stopped, the last good checkpoint is kept."""
