"""What each speed lever of the update gives, as ratios measured side by side in one run.

    python benchmarks/levers.py [--cases Pendulum-v1:vanilla:cpu HalfCheetah-v5:vanilla:paper ...]

For each case the update is timed with the lever off and on (same agent, same batch sizes):
- blocked no-grad kernel: the [B, N, N] argmax kernel built in cache-sized blocks of states;
- fused Adam: one fused kernel over all parameters instead of the per-parameter loop;
- fast dropout: a uniform_-and-compare mask instead of nn.Dropout's bernoulli_.
Writes data/benchmarks/levers.csv.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from update_microbench import fill, time_updates

import rbf_tutorial.rbf as rbf
from rbf_tutorial import RBFDQN, preset
from rbf_tutorial.networks import FastDropout
from rbf_tutorial.run_dir import write_csv


def set_blocking(agent: RBFDQN, on: bool) -> None:
    rbf.NO_GRAD_BLOCK_ELEMENTS = DEFAULT_BLOCK if on else 1 << 62


def set_fused_adam(agent: RBFDQN, on: bool) -> None:
    groups = [{"params": g["params"], "lr": g["lr"]} for g in agent.optimizer.param_groups]
    agent.optimizer = torch.optim.Adam(groups, fused=on, foreach=False if not on else None)


def set_fast_dropout(agent: RBFDQN, on: bool) -> None:
    for net in (agent.online, agent.target):
        layers = net.locations.net
        for i, layer in enumerate(layers):
            if isinstance(layer, (FastDropout, torch.nn.Dropout)):
                layers[i] = FastDropout(layer.p) if on else torch.nn.Dropout(layer.p)


DEFAULT_BLOCK = rbf.NO_GRAD_BLOCK_ELEMENTS
LEVERS = {
    "blocked no-grad kernel": set_blocking,
    "fused Adam": set_fused_adam,
    "fast dropout": set_fast_dropout,
}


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
        agent = RBFDQN(preset(task, variant, scale), seed=0, device="cpu")
        fill(agent, 2 * agent.config.batch_size)
        for lever, switch in LEVERS.items():
            switch(agent, False)
            off = time_updates(agent, args.repeats)
            switch(agent, True)
            on = time_updates(agent, args.repeats)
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
        agent.env.close()
    write_csv(Path(args.out), list(rows[0]), rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
