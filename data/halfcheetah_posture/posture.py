"""Does a HalfCheetah agent run upright or on its back? python posture.py CHECKPOINT.pt ... [--episodes 10]

For each RBF-DQN checkpoint, plays greedy episodes of HalfCheetah-v5 from start seeds 30_000 + i (no
evaluation of training uses them) and prints, per episode and over them all, the return, the forward
distance (metres), the torso's mean pitch from step 200 on (qpos[2], radians; 0 is upright, about pi is on
its back) and the share of steps with cos(pitch) < 0 (upside down). One torch thread.
"""

import argparse

import numpy as np
import torch

from rbf_tutorial import RBFDQN
from rbf_tutorial.envs import make_env

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("checkpoints", nargs="+")
parser.add_argument("--episodes", type=int, default=10)
args = parser.parse_args()
torch.set_num_threads(1)
for path in args.checkpoints:
    agent, env = RBFDQN.load(path, device="cpu"), make_env("HalfCheetah-v5")
    returns, shares = [], []
    for i in range(args.episodes):
        obs, _ = env.reset(seed=30_000 + i)
        start, total, pitch, done = env.unwrapped.data.qpos[0], 0.0, [], False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(agent.act(obs, explore=False))
            total, done = total + reward, terminated or truncated
            pitch.append(env.unwrapped.data.qpos[2])
        pitch = np.asarray(pitch)
        share = float(
            np.mean(np.cos(pitch) < 0)
        )  # the joint's angle is not wrapped: a somersault is upright again
        returns.append(total)
        shares.append(share)
        print(
            f"{path}: episode {i}: return {total:.1f}, {env.unwrapped.data.qpos[0] - start:.1f} m forward, "
            f"pitch from step 200 {pitch[200:].mean():+.2f} rad, "
            f"upside down {share:.2f} of {len(pitch)} steps"
        )
    print(
        f"{path}: {args.episodes} episodes: return {np.mean(returns):.1f}, upside down {np.mean(shares):.2f} "
        f"of the steps (episodes from {min(shares):.2f} to {max(shares):.2f})"
    )
    env.close()
