"""Does a HalfCheetah agent run upright or on its back? python posture.py CHECKPOINT.pt ... [--episodes 10]

For each RBF-DQN checkpoint, plays greedy episodes of HalfCheetah-v5 from start seeds 30_000 + i (no
evaluation of training uses them; `diagnostics.greedy_episodes`, not played past the time limit) and prints,
per episode and over them all, the return, the torso's mean pitch from step 200 on (observation 1, qpos[2],
radians; 0 is upright, about pi is on its back) and the share of steps with cos(pitch) < 0 (upside down; the
joint's angle is not wrapped, so a full somersault counts as upright again). One torch thread.
"""

import argparse

import numpy as np
import torch

from rbf_tutorial import RBFDQN
from rbf_tutorial.diagnostics import greedy_episodes

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("checkpoints", nargs="+")
parser.add_argument("--episodes", type=int, default=10)
args = parser.parse_args()
torch.set_num_threads(1)
for path in args.checkpoints:
    agent = RBFDQN.load(path, device="cpu")
    returns, shares = [], []
    for i, episode in enumerate(greedy_episodes(agent, args.episodes, seed=30_000, past_limit=0)):
        pitch = episode["obs"][:, 1]  # HalfCheetah-v5 observes qpos[1:]: rootz, then rooty, the pitch
        share = float(np.mean(np.cos(pitch) < 0))
        returns.append(episode["rewards"].sum())
        shares.append(share)
        print(
            f"{path}: episode {i}: return {returns[-1]:.1f}, "
            f"pitch from step 200 {pitch[200:].mean():+.2f} rad, "
            f"upside down {share:.2f} of {len(pitch)} steps"
        )
    print(
        f"{path}: {args.episodes} episodes: return {np.mean(returns):.1f}, upside down {np.mean(shares):.2f} "
        f"of the steps (episodes from {min(shares):.2f} to {max(shares):.2f})"
    )
