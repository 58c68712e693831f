"""Benchmark (c): training throughput (environment steps per second, one update per step) of the
cpu-scale `rainbow` and `vanilla` agents against stable-baselines3 SAC (its defaults: one gradient
step per environment step), same thread count, same run.

    python benchmarks/throughput.py [--tasks Pendulum-v1 Hopper-v5] [--steps 1500] [--warmup 500]
    python benchmarks/throughput.py --tasks Hopper-v5 --variants vanilla rainbow dist_double_per_noisy

Evaluation is switched off for all three; the clock runs over `--steps` steps after `--warmup`
steps (so that every agent is updating). Writes data/benchmarks/throughput.csv (`--out`), with the
CPU's model in each row (speeds and the matrix products' precision depend on it).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import torch

from rbf_tutorial import RBFDQN, make_env, preset
from rbf_tutorial.networks import cpu_bf16_units
from rbf_tutorial.run_dir import cpu_model, write_csv


def ours(task: str, variant: str, steps: int, warmup: int) -> float:
    config = preset(task, variant, "cpu")
    config = dataclasses.replace(
        config,
        eval_every=10**9,
        checkpoint_every=10**9,
        total_steps=warmup + steps,
        learning_starts=min(config.learning_starts, warmup),
    )
    agent = RBFDQN(config, seed=0, device="cpu")
    agent.learn(warmup, progress_bar=False)
    start = time.perf_counter()
    agent.learn(steps, progress_bar=False, reset_num_timesteps=False)  # continue counting
    return steps / (time.perf_counter() - start)


def sac(task: str, steps: int, warmup: int) -> float:
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", make_env(task), seed=0, device="cpu", learning_starts=min(100, warmup))
    model.learn(warmup)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--tasks", nargs="+", default=["Pendulum-v1", "Hopper-v5"])
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--warmup", type=int, default=500)
    parser.add_argument(
        "--variants", nargs="+", default=["vanilla", "rainbow"], help="our variants (rbf_tutorial.VARIANTS)"
    )
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    parser.add_argument("--out", default="data/benchmarks/throughput.csv")
    args = parser.parse_args()
    for task in args.tasks:  # bad names fail here, with the accepted ones, before any timing
        for variant in args.variants:
            preset(task, variant, "cpu")
    if args.threads:
        torch.set_num_threads(args.threads)
    cpu = f"{cpu_model()}, bf16 units: {cpu_bf16_units()}"
    print(f"torch threads: {torch.get_num_threads()} (all agents); CPU: {cpu}")
    rows = []
    for task in args.tasks:
        results = {"SB3 SAC (defaults)": sac(task, args.steps, args.warmup)}
        for variant in args.variants:
            results[f"RBF-DQN {variant} (cpu)"] = ours(task, variant, args.steps, args.warmup)
        for name, sps in results.items():
            ratio = sps / results["SB3 SAC (defaults)"]
            rows.append(
                {
                    "task": task,
                    "agent": name,
                    "steps_per_second": round(sps, 1),
                    "ratio_to_sac": round(ratio, 2),
                    "threads": torch.get_num_threads(),
                    "timed_steps": args.steps,
                    "cpu": cpu,
                }
            )
            print(f"{task:<14}{name:<26}{sps:>8.1f} steps/s  {ratio:>5.2f}x SAC", flush=True)
    write_csv(Path(args.out), list(rows[0]), rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
