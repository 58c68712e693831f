"""What each speed lever of the update gives, as ratios measured side by side in one run.

    python benchmarks/levers.py [--cases Pendulum-v1:vanilla:cpu HalfCheetah-v5:vanilla:paper ...]

Each lever is a Config field; for each case the update is timed
with the lever off and on, on two agents built alike (same seed, same filled buffer) but for it:
- kernel_block_elements: the [B, N, N] argmax kernel built in cache-sized blocks of states (off: None);
- fused_adam: one fused kernel over all parameters instead of the per-parameter loop;
- fast_dropout: a uniform_-and-compare mask instead of nn.Dropout's bernoulli_;
- matmul_precision: float32 products computed with bfloat16 inside (this one changes the numbers).
Writes data/benchmarks/levers.csv.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import torch
from common import fill, time_updates

from rbf_tutorial import RBFDQN, Config, preset
from rbf_tutorial.run_dir import write_csv

DEFAULTS = Config()
LEVERS = {
    "blocked no-grad kernel": ("kernel_block_elements", None, DEFAULTS.kernel_block_elements),
    "fused Adam": ("fused_adam", False, True),
    "fast dropout": ("fast_dropout", False, True),
    "bf16 matrix products": ("matmul_precision", "float32", "bf16"),
}
"""lever -> (Config field, value off, value on)."""


def timed(config: Config, repeats: int) -> float:
    agent = RBFDQN(config, seed=0, device="cpu")
    fill(agent, 2 * config.batch_size)
    seconds = time_updates(agent, repeats)
    agent.env.close()
    return seconds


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
            "HalfCheetah-v5:vanilla:cpu",
            "HalfCheetah-v5:vanilla:paper",
        ],
    )
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--out", default="data/benchmarks/levers.csv")
    args = parser.parse_args()
    rows = []
    print(f"torch threads {torch.get_num_threads()}")
    print(f"{'case':<32}{'lever':<24}{'off ms':>9}{'on ms':>9}{'speed-up':>9}")
    for case in args.cases:
        task, variant, scale = case.split(":")
        config = preset(task, variant, scale)
        for lever, (field, off_value, on_value) in LEVERS.items():
            off = timed(dataclasses.replace(config, **{field: off_value}), args.repeats)
            on = timed(dataclasses.replace(config, **{field: on_value}), args.repeats)
            rows.append(
                {
                    "case": case,
                    "lever": lever,
                    "off_ms": round(1e3 * off, 2),
                    "on_ms": round(1e3 * on, 2),
                    "speedup": round(off / on, 3),
                    "threads": torch.get_num_threads(),
                }
            )
            print(f"{case:<32}{lever:<24}{1e3 * off:>9.2f}{1e3 * on:>9.2f}{off / on:>9.2f}", flush=True)
    write_csv(Path(args.out), list(rows[0]), rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
