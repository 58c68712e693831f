"""What each speed lever of the update gives, as ratios measured side by side in one run.

    python benchmarks/levers.py [--cases Pendulum-v1:vanilla:cpu Hopper-v5:rainbow:cpu ...] [--threads 1]

Each lever is a Config field; for each case the update is timed with the lever off and on, on two
agents built alike (same seed, same filled buffer) but for it, their updates alternating:
- kernel_block_elements: the [B, N, N] argmax kernel built in cache-sized blocks of states (off: None);
- fused_adam: one fused kernel over all parameters instead of the per-parameter loop;
- fast_dropout: a uniform_-and-compare mask instead of nn.Dropout's bernoulli_;
- matmul_precision: float32 products computed with bfloat16 inside (this one changes the numbers);
- compile: torch.compile of the loss (forward and backward) and of the greedy action; its compile
  time is the first update's seconds (first_off_s, first_on_s), amortised over a run.
Every other field is the preset's (so matmul_precision is 'auto': bf16 on CPUs with bf16 units).
Then the RBF kernel at the centroids, [B, N, N] without autograd: softmax's max pass kept (the
general rbf_q) against skipped (q_at_centroids), at the cpu-scale shapes.
Writes data/benchmarks/levers.csv.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path

import torch
from common import fill

from rbf_tutorial import RBFDQN, Config, preset
from rbf_tutorial.rbf import q_at_centroids, rbf_q
from rbf_tutorial.run_dir import write_csv

DEFAULTS = Config()
LEVERS = {
    "blocked no-grad kernel": ("kernel_block_elements", None, DEFAULTS.kernel_block_elements),
    "fused Adam": ("fused_adam", False, True),
    "fast dropout": ("fast_dropout", False, True),
    "bf16 matrix products": ("matmul_precision", "float32", "bf16"),
    "torch.compile": ("compile", False, True),
}
"""lever -> (Config field, value off, value on)."""


def timed_pair(off: Config, on: Config, repeats: int) -> tuple[float, float, float, float]:
    """(median seconds per update off, on, first update's seconds off, on: compile time included).

    The two agents' updates alternate, so that a slower or faster spell of the machine falls on
    both alike."""
    agents = []
    firsts = []
    for config in (off, on):
        agent = RBFDQN(config, seed=0, device="cpu")
        fill(agent, 2 * config.batch_size)
        start = time.perf_counter()
        agent.update()
        firsts.append(time.perf_counter() - start)
        for _ in range(3):
            agent.update()
        agents.append(agent)
    samples: list[list[float]] = [[], []]
    for _ in range(repeats):
        for agent, times in zip(agents, samples):
            start = time.perf_counter()
            agent.update()
            times.append(time.perf_counter() - start)
    for agent in agents:
        agent.env.close()
    return statistics.median(samples[0]), statistics.median(samples[1]), firsts[0], firsts[1]


def kernel_rows(repeats: int) -> list[dict]:
    """Q at the centroids ([B, N, N], no autograd) with softmax's max pass and without it."""
    rows = []
    for task, n, a in (("Pendulum-v1", 50, 1), ("Hopper-v5", 50, 3), ("HalfCheetah-v5", 100, 6)):
        centroids, values = torch.rand(256, n, a) * 2 - 1, torch.randn(256, n)
        with torch.no_grad():
            calls = {
                "max pass": lambda: rbf_q(centroids, values, centroids, 1.0),
                "skipped": lambda: q_at_centroids(centroids, values, 1.0),
            }
            times = {}
            for name, call in calls.items():
                for _ in range(5):
                    call()
                samples = []
                for _ in range(repeats * 10):
                    start = time.perf_counter()
                    call()
                    samples.append(time.perf_counter() - start)
                times[name] = statistics.median(samples)
        rows.append(
            {
                "case": f"{task}:kernel [256, {n}, {n}], A={a}",
                "lever": "no max pass at the centroids",
                "off_ms": round(1e3 * times["max pass"], 3),
                "on_ms": round(1e3 * times["skipped"], 3),
                "speedup": round(times["max pass"] / times["skipped"], 3),
                "first_off_s": "",
                "first_on_s": "",
                "threads": torch.get_num_threads(),
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--cases",
        nargs="+",
        default=[
            "Pendulum-v1:vanilla:cpu",
            "Pendulum-v1:rainbow:cpu",
            "Hopper-v5:vanilla:cpu",
            "Hopper-v5:rainbow:cpu",
            "Pendulum-v1:rainbow:paper",
        ],
    )
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1: a sweep's)")
    parser.add_argument("--out", default="data/benchmarks/levers.csv")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    print(f"torch threads {torch.get_num_threads()}")
    print(f"{'case':<32}{'lever':<24}{'off ms':>9}{'on ms':>9}{'speed-up':>9}")
    for case in args.cases:
        task, variant, scale = case.split(":")
        config = preset(task, variant, scale)
        for lever, (field, off_value, on_value) in LEVERS.items():
            off, on, first_off, first_on = timed_pair(
                dataclasses.replace(config, **{field: off_value}),
                dataclasses.replace(config, **{field: on_value}),
                args.repeats,
            )
            rows.append(
                {
                    "case": case,
                    "lever": lever,
                    "off_ms": round(1e3 * off, 2),
                    "on_ms": round(1e3 * on, 2),
                    "speedup": round(off / on, 3),
                    "first_off_s": round(first_off, 2),
                    "first_on_s": round(first_on, 2),
                    "threads": torch.get_num_threads(),
                }
            )
            print(f"{case:<32}{lever:<24}{1e3 * off:>9.2f}{1e3 * on:>9.2f}{off / on:>9.2f}", flush=True)
    for row in kernel_rows(args.repeats):
        rows.append(row)
        print(
            f"{row['case']:<32}{row['lever']:<24}{row['off_ms']:>9.3f}{row['on_ms']:>9.3f}{row['speedup']:>9.2f}"
        )
    write_csv(Path(args.out), list(rows[0]), rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
