"""Benchmark (d): wall-clock seconds until the mean return over 50 greedy evaluation episodes,
evaluated every 1000 steps, first reaches -200 on Pendulum-v1, ours against SB3 SAC (defaults),
seeds 0 to 4, with the same evaluation start states (the same evaluation seeds) for both.

    python benchmarks/time_to_solve.py [--variant rainbow] [--seeds 0 1 2 3 4] [--max-steps 20000]

Seconds are training time: the time spent in the evaluations themselves is excluded for both.
For two agents side by side on a 2-core machine, run one process per agent with one thread each
(OMP_NUM_THREADS=1 ... --agents sac, and ... --agents ours); the rows record the thread count.
Writes data/benchmarks/time_to_solve.csv.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rbf_tutorial import RBFDQN, make_env, preset
from rbf_tutorial.run_dir import write_csv

TASK, THRESHOLD, EVERY, EPISODES = "Pendulum-v1", -200.0, 1000, 50


def eval_seeds(seed: int) -> list[int]:
    """The evaluation start states of RBFDQN.evaluate, shared with SAC."""
    return [10_000 + 1_000 * seed + i for i in range(EPISODES)]


def greedy_returns(act, seed: int) -> np.ndarray:
    envs = gym.vector.SyncVectorEnv([lambda: make_env(TASK) for _ in range(EPISODES)])
    obs, _ = envs.reset(seed=eval_seeds(seed))
    returns, running = np.zeros(EPISODES), np.ones(EPISODES, dtype=bool)
    while running.any():
        obs, reward, terminated, truncated, _ = envs.step(act(obs))
        returns += reward * running
        running &= ~(terminated | truncated)
    envs.close()
    return returns


def ours(variant: str, seed: int, max_steps: int) -> tuple[float, float]:
    config = dataclasses.replace(
        preset(TASK, variant, "cpu"), eval_every=EVERY, eval_episodes=EPISODES, total_steps=max_steps
    )
    agent = RBFDQN(config, seed=seed, device="cpu")
    found: list[tuple[float, float]] = []

    def stop_when_solved(agent, row):
        if row["mean_return"] >= THRESHOLD:
            found.append((row["step"], row["train_seconds"]))
            return False
        return True

    agent.learn(max_steps, callback=stop_when_solved, progress_bar=False)
    return found[0] if found else (float("nan"), float("nan"))


def sac(seed: int, max_steps: int) -> tuple[float, float]:
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    class Evaluate(BaseCallback):
        def __init__(self):
            super().__init__()
            self.eval_time, self.result, self.start = 0.0, None, time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps % EVERY:
                return True
            t = time.perf_counter()
            mean = greedy_returns(lambda o: self.model.predict(o, deterministic=True)[0], seed).mean()
            self.eval_time += time.perf_counter() - t
            if mean >= THRESHOLD:
                self.result = (self.num_timesteps, time.perf_counter() - self.start - self.eval_time)
                return False
            return True

    callback = Evaluate()
    SAC("MlpPolicy", make_env(TASK), seed=seed, device="cpu").learn(max_steps, callback=callback)
    return callback.result or (float("nan"), float("nan"))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--variant", default="rainbow")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--max-steps", type=int, default=20_000)
    parser.add_argument("--agents", nargs="+", default=["ours", "sac"], choices=["ours", "sac"])
    parser.add_argument("--out", default="data/benchmarks/time_to_solve.csv")
    args = parser.parse_args()
    rows = []
    print(
        f"torch threads: {torch.get_num_threads()}; threshold {THRESHOLD} on {EPISODES} greedy episodes "
        f"every {EVERY} steps"
    )
    for seed in args.seeds:
        candidates = {
            "ours": (f"RBF-DQN {args.variant} (cpu)", lambda: ours(args.variant, seed, args.max_steps)),
            "sac": ("SB3 SAC (defaults)", lambda: sac(seed, args.max_steps)),
        }
        for name, fn in (candidates[agent] for agent in args.agents):
            step, seconds = fn()
            rows.append(
                {
                    "agent": name,
                    "seed": seed,
                    "steps_to_solve": step,
                    "seconds_to_solve": round(seconds, 1),
                    "threads": torch.get_num_threads(),
                }
            )
            print(f"seed {seed}  {name:<26} steps {step:>7}  seconds {seconds:>7.1f}", flush=True)
    for name in dict.fromkeys(r["agent"] for r in rows):
        mine = [r for r in rows if r["agent"] == name]
        print(
            f"{name:<26} median steps {statistics.median(r['steps_to_solve'] for r in mine):>7}  "
            f"median seconds {statistics.median(r['seconds_to_solve'] for r in mine):>7.1f}"
        )
    write_csv(Path(args.out), list(rows[0]), rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
