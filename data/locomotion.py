"""Does a MuJoCo agent move forward, or only stay up?

    python data/locomotion.py CHECKPOINT.pt ... [--episodes 10]

For Ant-v5 and Humanoid-v5 the return mixes a reward for staying up (the healthy reward per step: 1 for Ant,
5 for Humanoid) with the forward velocity (weight 1 for Ant, 1.25 for Humanoid, whose velocity is its centre
of mass's; summed over an episode, weight x distance / dt, dt 0.05 s for Ant and 0.015 s for Humanoid) and the
control and contact costs, so a return alone does not say whether the agent walks. For each RBF-DQN
checkpoint this plays greedy episodes from start seeds 30_000 + i (no evaluation of training uses them)
and prints, per episode and on average, the return, the length, the distance travelled along x (the
environment's `x_position`, the torso's, at the end less at the start, metres) and the sums of the reward's
parts as the environment reports them in `info` (for Ant and Humanoid reward_survive, reward_forward,
reward_ctrl and reward_contact, which add up to the reward). One torch thread.
"""

import argparse

import numpy as np
import torch

from rbf_tutorial import RBFDQN


def parts_text(record: dict) -> str:
    parts = {key.removeprefix("reward_"): value for key, value in record.items() if key.startswith("reward_")}
    return ", ".join(f"{name} {value:.1f}" for name, value in parts.items())


def play(agent: RBFDQN, seed: int) -> dict:
    """One greedy episode: its return, length, x distance and the sum of each reward part in `info`
    (the keys that start with reward_; Hopper-v5, for one, has no contact cost)."""
    env = agent.make_env_copy()
    obs, info = env.reset(seed=seed)
    if "x_position" not in info:
        raise SystemExit(f"{agent.env_id} reports no x_position: locomotion.py reads MuJoCo locomotion tasks")
    start, total, length, parts = info["x_position"], 0.0, 0, {}
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(agent.predict(obs)[0])
        total, length, done = total + float(reward), length + 1, terminated or truncated
        for key, value in info.items():
            if key.startswith("reward_"):
                parts[key] = parts.get(key, 0.0) + float(value)
    env.close()
    return dict(ret=total, length=length, distance=float(info["x_position"] - start), **parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for path in args.checkpoints:
        agent = RBFDQN.load(path, device="cpu")
        episodes = [play(agent, 30_000 + i) for i in range(args.episodes)]
        for i, e in enumerate(episodes):
            parts = parts_text(e)
            print(
                f"{path}: episode {i}: return {e['ret']:.1f} in {e['length']} steps, "
                f"x distance {e['distance']:+.2f} m ({parts})"
            )
        mean = {key: np.mean([e[key] for e in episodes]) for key in episodes[0]}
        distances = [e["distance"] for e in episodes]
        parts = parts_text(mean)
        print(
            f"{path}: {args.episodes} episodes at {agent.num_timesteps} steps: return {mean['ret']:.1f}, "
            f"length {mean['length']:.0f}, x distance {mean['distance']:+.2f} m "
            f"(from {min(distances):+.2f} to {max(distances):+.2f}; "
            f"{parts})"
        )


if __name__ == "__main__":
    main()
