"""SB3 SAC (its defaults) trained with our evaluation protocol, for learning curves side by side.

    python benchmarks/sac_baseline.py --task Hopper-v5 --seed 0 --steps 200000 --out ~/sweeps/sac_hopper
    python benchmarks/sac_baseline.py ... --resume        # after a kill: continue from the last checkpoint

Every `--eval-every` steps (default the task's preset: 10 x steps per episode), `--eval-episodes`
greedy episodes (deterministic=True) start from the same evaluation seeds as `RBFDQN.evaluate` with
the same seed (10_000 + 1_000 x seed + i), so SAC and our agents are scored on the same start states.
At the end, 100 greedy episodes as our runs' final evaluation. The run folder has the files of one
of our run directories that the report and the plots read:

    OUT/Hopper-v5_sac_seed0/
        config.json               SAC's hyperparameters (SB3 defaults) and the protocol
        run.json                  task, seed, steps, threads, versions
        evaluations.csv           step, wall_seconds, train_seconds, mean/std/min/max return, episodes
        episodes.csv              step, episode, return, length of every training episode (SAC's own
                                  stochastic actions), as our runs' episodes.csv
        final_evaluation.json     final_mean_return, final_std_return over 100 episodes
        checkpoints/last.zip      model and replay buffer at the last evaluation (resume continues)

Seconds are training time: the evaluations are excluded (`train_seconds`). One torch thread by
default (`--threads`), as our cpu-scale runs.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rbf_tutorial import make_env, preset
from rbf_tutorial.run_dir import EVAL_FIELDS, INTEGER_FIELDS, read_csv, write_csv, write_json
from rbf_tutorial.sweep import versions

EPISODE_COLUMNS = ["step", "episode", "return", "length"]  # of our runs' episodes.csv, the ones SAC has


def greedy_returns(model, task: str, seed: int, episodes: int) -> np.ndarray:
    """Returns of `episodes` greedy episodes from the evaluation seeds of RBFDQN.evaluate."""
    envs = gym.vector.SyncVectorEnv([lambda: make_env(task) for _ in range(episodes)])
    first = 10_000 + 1_000 * seed
    obs, _ = envs.reset(seed=[first + i for i in range(episodes)])
    returns, running = np.zeros(episodes), np.ones(episodes, dtype=bool)
    while running.any():
        obs, reward, terminated, truncated, _ = envs.step(model.predict(obs, deterministic=True)[0])
        returns += reward * running
        running &= ~(terminated | truncated)
    envs.close()
    return returns


def train(task: str, seed: int, steps: int, out: Path, eval_every: int, eval_episodes: int, resume: bool):
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    root = out / f"{task}_sac_seed{seed}"
    checkpoint = root / "checkpoints" / "last.zip"
    buffer = root / "checkpoints" / "last.buffer.pkl"
    if (root / "final_evaluation.json").is_file():
        print(f"{root} is finished")
        return
    if root.exists() and not resume:
        raise SystemExit(f"{root} exists: continue it with --resume or choose another --out")
    root.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    episodes: list[dict] = []  # the training episodes, as our runs log them
    env = make_env(task)
    if resume and checkpoint.is_file():
        model = SAC.load(checkpoint, env=env, device="cpu")
        model.load_replay_buffer(buffer)
        done = model.num_timesteps
        rows = [
            {k: int(v) if k in INTEGER_FIELDS else v for k, v in r.items()}
            for r in read_csv(root / "evaluations.csv")
            if r["step"] <= done
        ]
        episodes = [
            {k: int(v) if k in INTEGER_FIELDS else v for k, v in r.items()}
            for r in read_csv(root / "episodes.csv")
            if r["step"] <= done
        ]
        seconds = rows[-1]["train_seconds"] if rows else 0.0
        wall = rows[-1]["wall_seconds"] if rows else 0.0
    else:
        model = SAC("MlpPolicy", env, seed=seed, device="cpu")
        done, seconds, wall = 0, 0.0, 0.0
    write_json(
        root / "config.json",
        {
            "agent": "SB3 SAC, defaults",
            "policy": "MlpPolicy",
            "hyperparameters": _hyperparameters(model),
            "eval_every": eval_every,
            "eval_episodes": eval_episodes,
            "total_steps": steps,
        },
    )
    write_json(
        root / "run.json",
        {
            "env_id": task,
            "seed": seed,
            "total_steps": steps,
            "threads": torch.get_num_threads(),
            "versions": versions(),
        },
    )

    class Evaluate(BaseCallback):
        def __init__(self):
            super().__init__()
            self.start = time.perf_counter()
            self.eval_seconds = 0.0

        def _on_step(self) -> bool:
            step = self.num_timesteps
            for info in self.locals["infos"]:  # SB3's Monitor wrapper reports each finished episode
                if "episode" in info:
                    episodes.append(
                        {
                            "step": step,
                            "episode": len(episodes) + 1,
                            "return": float(info["episode"]["r"]),
                            "length": int(info["episode"]["l"]),
                        }
                    )
            if step % eval_every and step != steps:
                return True
            t = time.perf_counter()
            returns = greedy_returns(self.model, task, seed, eval_episodes)
            self.eval_seconds += time.perf_counter() - t
            elapsed = time.perf_counter() - self.start
            rows.append(
                {
                    "step": step,
                    "wall_seconds": round(wall + elapsed, 3),
                    "train_seconds": round(seconds + elapsed - self.eval_seconds, 3),
                    "mean_return": float(returns.mean()),
                    "std_return": float(returns.std()),
                    "min_return": float(returns.min()),
                    "max_return": float(returns.max()),
                    "episodes": eval_episodes,
                }
            )
            # the log first, then the buffer, then the model, each written whole and renamed into
            # place: a resume keeps only the rows up to the model's step, so a kill anywhere
            # repeats at most one evaluation and never pairs a model with another step's buffer
            write_csv(root / "evaluations.csv", EVAL_FIELDS, rows)
            write_csv(root / "episodes.csv", EPISODE_COLUMNS, episodes)
            self.model.save_replay_buffer(buffer.with_suffix(".tmp.pkl"))
            os.replace(buffer.with_suffix(".tmp.pkl"), buffer)
            self.model.save(checkpoint.with_suffix(".tmp.zip"))
            os.replace(checkpoint.with_suffix(".tmp.zip"), checkpoint)
            print(f"{task} SAC seed {seed}: step {step} return {returns.mean():.1f}", flush=True)
            return True

    model.learn(steps - done, callback=Evaluate(), reset_num_timesteps=done == 0)
    write_csv(root / "episodes.csv", EPISODE_COLUMNS, episodes)
    final = greedy_returns(model, task, seed, 100)
    write_json(
        root / "final_evaluation.json",
        {
            "final_mean_return": float(final.mean()),
            "final_std_return": float(final.std()),
            "final_episodes": 100,
            "total_steps": steps,
            "train_seconds": rows[-1]["train_seconds"],
        },
    )


def _hyperparameters(model) -> dict:
    names = (
        "learning_rate",
        "buffer_size",
        "learning_starts",
        "batch_size",
        "tau",
        "gamma",
        "train_freq",
        "gradient_steps",
        "ent_coef",
        "target_update_interval",
    )
    return {n: json.loads(json.dumps(getattr(model, n), default=str)) for n in names}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", default="Hopper-v5")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--eval-every", type=int, default=None, help="default: the task's preset")
    parser.add_argument("--eval-episodes", type=int, default=None, help="default: the task's preset")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args()
    for name in ("steps", "eval_every", "eval_episodes", "threads"):
        value = getattr(args, name)
        if value is not None and value <= 0:
            parser.error(f"--{name.replace('_', '-')} must be a positive integer, got {value}")
    torch.set_num_threads(args.threads)
    config = preset(args.task, "vanilla", "cpu")
    train(
        args.task,
        args.seed,
        args.steps,
        args.out.expanduser(),
        args.eval_every or config.eval_every,
        args.eval_episodes or config.eval_episodes,
        args.resume,
    )


if __name__ == "__main__":
    main()
