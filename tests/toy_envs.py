"""Tiny environments for unit tests: fast, deterministic, with awkward spaces on purpose."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class TargetReach(gym.Env):
    """Reward -||a - target(s)||, 20 steps per episode (truncation); asymmetric action bounds."""

    metadata = {"render_modes": []}

    def __init__(self, nan_after: int | None = None, render_mode: str | None = None):
        self.render_mode = render_mode  # Gymnasium's make passes it; TargetReach draws nothing
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(np.array([-3.0, 0.0], np.float32), np.array([-1.0, 5.0], np.float32))
        self.nan_after, self.total_steps = nan_after, 0

    def _target(self):
        low, high = self.action_space.low, self.action_space.high
        return low + (self.state + 1) / 2 * (high - low)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.state = self.np_random.uniform(-1, 1, size=2).astype(np.float32)
        self.t = 0
        return self.state.copy(), {}

    def step(self, action):
        reward = -float(np.linalg.norm(np.asarray(action) - self._target()))
        self.total_steps += 1
        if self.nan_after is not None and self.total_steps > self.nan_after:
            reward = float("nan")
        self.state = self.np_random.uniform(-1, 1, size=2).astype(np.float32)
        self.t += 1
        return self.state.copy(), reward, False, self.t >= 20, {}


class UnboundedActions(TargetReach):
    def __init__(self):
        super().__init__()
        self.action_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)


class ImageObservations(TargetReach):
    def __init__(self):
        super().__init__()
        self.observation_space = spaces.Box(0, 255, shape=(4, 4, 3), dtype=np.uint8)


class DictObservations(TargetReach):
    def __init__(self):
        super().__init__()
        self.observation_space = spaces.Dict({"x": spaces.Box(-1, 1, shape=(2,))})


class DiscreteActions(TargetReach):
    def __init__(self):
        super().__init__()
        self.action_space = spaces.Discrete(3)


class MultiDiscreteActions(TargetReach):
    def __init__(self):
        super().__init__()
        self.action_space = spaces.MultiDiscrete([3, 2])


gym.register("TargetReach-v0", entry_point=TargetReach)


# ---------------------------------------------------------------------- shared test helpers
def toy_config(variant: str | None = None, **changes):
    """The quick rainbow preset cut down for TargetReach: 200 steps, evaluations every 100 steps,
    checkpoints every 40, 20-step episodes, 3 evaluation episodes. variant: switch the Rainbow
    components as that name does (and name the config after them)."""
    import dataclasses

    from rbf_tutorial import preset
    from rbf_tutorial.variants import variant_switches

    base = preset("Pendulum-v1", "rainbow", "quick")
    fields = dict(
        task="TargetReach-v0",
        total_steps=200,
        eval_every=100,
        checkpoint_every=40,
        steps_per_episode=20,
        eval_episodes=3,
    )
    if variant is not None:
        fields.update(variant_switches(variant), variant=variant)
    fields.update(changes)
    return dataclasses.replace(base, **fields)


def read_rows(path):
    """A CSV file's rows as dicts of strings (as written)."""
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def files_under(root):
    """The files of a run directory, relative to it; TensorBoard's event files count as 'tensorboard/'."""
    from pathlib import Path

    root = Path(root)
    names = set()
    for path in root.rglob("*"):
        if path.is_file():
            rel = path.relative_to(root)
            names.add("tensorboard/" if rel.parts[0] == "tensorboard" else rel.as_posix())
    return names
