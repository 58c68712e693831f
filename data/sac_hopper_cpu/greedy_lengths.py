"""How SAC's greedy episodes end: python greedy_lengths.py CHECKPOINT.zip ... [--episodes 3]

For each SB3 checkpoint (benchmarks/sac_baseline.py writes RUN/checkpoints/last.zip; not committed: the
replay buffer beside it is 200 MB), plays greedy episodes of Hopper-v5 from start seeds 99_000 + i, which
no evaluation uses, and prints each one's return, length (1000 = no fall) and forward distance in metres.
"""

import argparse

from stable_baselines3 import SAC

from rbf_tutorial.envs import make_env

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("checkpoints", nargs="+")
parser.add_argument("--episodes", type=int, default=3)
args = parser.parse_args()
for path in args.checkpoints:
    model, env = SAC.load(path, device="cpu"), make_env("Hopper-v5")
    for i in range(args.episodes):
        obs, _ = env.reset(seed=99_000 + i)
        start, total, length, done = env.unwrapped.data.qpos[0], 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(model.predict(obs, deterministic=True)[0])
            total, length, done = total + reward, length + 1, terminated or truncated
        forward = env.unwrapped.data.qpos[0] - start
        print(f"{path}: episode {i}: return {total:.1f}, {length} steps, {forward:.2f} m forward")
    env.close()
