"""Checkpoint files: the agent's state as a weights-only torch file, its replay buffer beside it as .npz.

Both are written atomically (a temporary file, then a rename), so a killed process leaves the last
good file in place. Reading never unpickles arbitrary objects: `torch.load(weights_only=True)` and
`np.load(allow_pickle=False)`.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np
import torch

from .errors import CheckpointError, ReplayBufferError

CHECKPOINT_FORMAT = 1
"""Version of the checkpoint's layout; a file of another version is refused with a clear error."""

RESUME_HELP = (
    "resume without it (`train --resume --without-buffer`, or resume_buffer=False: training goes on "
    "with an empty replay buffer, so the result differs from an uninterrupted run) or start over in "
    "a new run directory"
)


def buffer_path(checkpoint: str | os.PathLike) -> Path:
    """Where the replay buffer of a checkpoint lives: last.pt -> last.buffer.npz."""
    return Path(checkpoint).with_suffix(".buffer.npz")


def write_checkpoint(path: str | os.PathLike, state: dict, buffer: tuple[dict, int] | None = None) -> Path:
    """Write a checkpoint atomically; buffer=(arrays, timesteps) writes the replay buffer beside it.

    Both files are written in full under temporary names before either is renamed into place, the
    buffer first: a kill leaves the previous pair, or the new one, unless it falls in the moment
    between the two renames."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    if buffer is not None:
        arrays, timesteps = buffer
        os.replace(_write_buffer_tmp(buffer_path(path), arrays, timesteps), buffer_path(path))
    os.replace(tmp, path)
    return path


def read_checkpoint(path: str | os.PathLike) -> dict:
    """A checkpoint's state dict, read weights-only; CheckpointError if it is unusable."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # truncated zip, garbage bytes, a pickle with arbitrary objects
        first_line = str(error).splitlines()[0] if str(error) else ""
        raise CheckpointError(
            f"{path} is not a readable RBF-DQN checkpoint (corrupt, truncated, or not written by "
            f"save): {type(error).__name__}: {first_line}"
        ) from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not an RBF-DQN checkpoint of format {CHECKPOINT_FORMAT}")
    return state


def write_buffer(path: str | os.PathLike, arrays: dict, timesteps: int) -> Path:
    """Save a replay buffer's state (arrays and scalars) with the step count it belongs to."""
    path = Path(path)
    os.replace(_write_buffer_tmp(path, arrays, timesteps), path)
    return path


def _write_buffer_tmp(path: Path, arrays: dict, timesteps: int) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, timesteps=np.asarray(timesteps), **{k: np.asarray(v) for k, v in arrays.items()})
    return tmp


def read_buffer(path: str | os.PathLike, expected_keys: set[str]) -> tuple[dict, int | None]:
    """A replay buffer's arrays and the step count saved with them (None in files that lack it).

    ReplayBufferError, naming the file and what to do, if it is missing, unreadable or holds other keys.
    """
    path = Path(path)
    if not path.is_file():
        raise ReplayBufferError(f"the replay buffer {path} is missing; {RESUME_HELP}")
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):  # a bare .npy array
            raise ValueError("not an .npz archive")
        with data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as error:
        raise ReplayBufferError(
            f"the replay buffer {path} is truncated or corrupt ({type(error).__name__}); {RESUME_HELP}"
        ) from None
    timesteps = int(arrays.pop("timesteps")) if "timesteps" in arrays else None
    if set(arrays) != set(expected_keys):
        raise ReplayBufferError(
            f"{path} is not a replay buffer of this agent (it holds {sorted(arrays)}, expected "
            f"{sorted(expected_keys)}); {RESUME_HELP}"
        )
    return arrays, timesteps
