"""Diagnostics of every trial of a sweep at its latest checkpoint (for a search, the pause at the rung
where it stopped), with the Hopper-specific forward velocity (observation 5, the torso's x velocity)
beside the library's quantities (rbf_tutorial/diagnostics.py):

    python data/hopper_cpu_search/diagnose_checkpoints.py ~/sweeps/hopper_cpu_search OUT.csv

Five greedy episodes per checkpoint, the batch generator seeded 0, one torch thread.
"""

import csv
import glob
import json
import os
import sys

import numpy as np
import torch

from rbf_tutorial import RBFDQN
from rbf_tutorial.diagnostics import centroid_stats, greedy_episodes, update_stats, value_vs_returns

torch.set_num_threads(1)
rows = []
for path in sorted(glob.glob(os.path.expanduser(sys.argv[1]) + "/runs/*/checkpoints/last.pt")):
    name = path.split("/runs/")[1].split("/")[0]
    agent = RBFDQN.load(path, device="cpu")
    agent.load_buffer(path.replace("last.pt", "last.buffer.npz"))
    episodes = greedy_episodes(agent, 5)
    obs = np.concatenate([e["obs"] for e in episodes])
    actions = np.concatenate([e["actions"] for e in episodes])
    row = {
        "run": name,
        "step": agent.num_timesteps,
        "greedy_return": float(np.mean([e["rewards"].sum() for e in episodes])),
        "episode_length": float(np.mean([len(e["rewards"]) for e in episodes])),
        "x_velocity": float(obs[:, 5].mean()),
    }
    row |= value_vs_returns(episodes, agent.config.gamma)
    row |= centroid_stats(agent, obs, actions)
    row |= update_stats(agent)
    rows.append(row)
    print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}), flush=True)
with open(sys.argv[2], "w", newline="") as f:
    writer = csv.DictWriter(f, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
