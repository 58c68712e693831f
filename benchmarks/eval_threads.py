"""Benchmark: greedy evaluation with one torch thread against two, side by side in one run.

    python benchmarks/eval_threads.py [--checkpoints data/checkpoints/hopper_rainbow_cpu_seed0.pt ...]
        [--episodes 1] [--rounds 3] [--note "beside two training runs"]

A greedy step puts one observation through the cpu-scale networks, too little work to split across
threads. Each round evaluates every checkpoint on the same unseen start states with 1 and then 2
threads (so both see the same episodes, and whatever else the machine runs at that time); the ratio
of their seconds is the result. Writes data/benchmarks/eval_threads.csv (`--out`), with the CPU's
model and `--note` (what else was running) in each row.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from rbf_tutorial import RBFDQN
from rbf_tutorial.run_dir import cpu_model, write_csv

DATA = Path(__file__).parent.parent / "data"
UNSEEN = 900_000  # evaluation seeds no shipped run used (theirs are 10_000 + 1_000 seed + i)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--checkpoints",
        nargs="+",
        default=[str(DATA / "checkpoints" / f"{n}_rainbow_cpu_seed0.pt") for n in ("hopper", "halfcheetah")],
    )
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--note", default="", help="what else ran on the machine meanwhile")
    parser.add_argument("--out", default=str(DATA / "benchmarks" / "eval_threads.csv"))
    args = parser.parse_args()

    rows = []
    for path in args.checkpoints:
        agent = RBFDQN.load(path, device="cpu")
        seconds: dict[int, list[float]] = {1: [], 2: []}
        for r in range(args.rounds):
            for threads in (1, 2):
                torch.set_num_threads(threads)
                start = time.perf_counter()
                returns = agent.evaluate(args.episodes, seed=UNSEEN)
                seconds[threads].append(time.perf_counter() - start)
                print(
                    f"{Path(path).name} round {r} threads {threads}: {seconds[threads][-1]:.2f} s, "
                    f"return {returns.mean():.1f}"
                )
        one, two = statistics.median(seconds[1]), statistics.median(seconds[2])
        rows.append(
            dict(
                checkpoint=Path(path).name,
                task=agent.env_id,
                episodes=args.episodes,
                rounds=args.rounds,
                seconds_1_thread=round(one, 3),
                seconds_2_threads=round(two, 3),
                ratio_2_over_1=round(two / one, 2),
                cpu=cpu_model(),
                torch=torch.__version__,
                note=args.note,
            )
        )
        print(rows[-1])
    write_csv(args.out, list(rows[0]), rows)


if __name__ == "__main__":
    main()
