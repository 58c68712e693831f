"""Benchmark (a): milliseconds per update of every variant at every scale, against its FLOP floor.

    python benchmarks/update_microbench.py [--tasks Pendulum-v1 Hopper-v5 HalfCheetah-v5]
        [--scales quick cpu paper] [--variants ...] [--repeats 10] [--device auto]

Prints a table and writes data/benchmarks/update_microbench.csv (or --out). The FLOP floor is the
update's FLOPs (counted from the shapes, rbf_tutorial.flops) divided by the matmul rate of the
precision the update uses (Config.matmul_precision as resolved on this machine: bf16 inside on CPUs
with bf16 units), both rates measured in the same run and printed; ratio = measured / floor (1.0
would be a perfect matmul machine), ratio_f32 the same against the float32 rate.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import torch
from common import fill, time_updates

from rbf_tutorial import RBFDQN, preset
from rbf_tutorial.flops import matmul_rate, update_flops
from rbf_tutorial.run_dir import write_csv

VARIANTS = ["vanilla", "double", "per", "dueling", "distributional", "noisy", "nstep", "rainbow"]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--tasks", nargs="+", default=["Pendulum-v1", "Hopper-v5", "HalfCheetah-v5"])
    parser.add_argument("--scales", nargs="+", default=["quick", "cpu", "paper"])
    parser.add_argument("--variants", nargs="+", default=VARIANTS)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--out", default="data/benchmarks/update_microbench.csv")
    args = parser.parse_args()

    device = RBFDQN(preset("Pendulum-v1", "vanilla", "quick"), device=args.device).device
    if device.type == "cuda":
        name = torch.cuda.get_device_name(device)
        a, b = torch.randn(4096, 4096, device=device), torch.randn(4096, 4096, device=device)
        a @ b
        torch.cuda.synchronize()
        t = time.perf_counter()
        for _ in range(20):
            a @ b
        torch.cuda.synchronize()
        rates = {"float32": 20 * 2 * 4096**3 / (time.perf_counter() - t)}
        rates["bf16"] = rates["float32"]  # the bf16 switch is a CPU (oneDNN) one
    else:
        name = platform.processor() or platform.machine()
        rates = {precision: matmul_rate(precision=precision) for precision in ("float32", "bf16")}
    print(
        f"device: {name} ({device}), torch threads {torch.get_num_threads()}, matmul rate "
        f"float32 {rates['float32'] / 1e9:.1f} GFLOP/s, bf16 inside {rates['bf16'] / 1e9:.1f} GFLOP/s"
    )
    rows = []
    header = (
        f"{'task':<16}{'scale':<7}{'variant':<16}{'precision':>10}{'ms/update':>10}{'GFLOP':>9}"
        f"{'floor ms':>10}{'ratio':>8}{'ratio_f32':>10}"
    )
    print(header)
    for task in args.tasks:
        for scale in args.scales:
            for variant in args.variants:
                config = preset(task, variant, scale)
                agent = RBFDQN(config, seed=0, device=args.device)
                fill(agent, 2 * config.batch_size + config.n_step)
                seconds = time_updates(agent, args.repeats)
                flops = update_flops(config, agent.obs_dim, agent.action_dim)["total"]
                precision = "float32" if device.type == "cuda" else agent.online.precision
                floor = flops / rates[precision]
                row = {
                    "task": task,
                    "scale": scale,
                    "variant": variant,
                    "device": name,
                    "threads": torch.get_num_threads(),
                    "ms_per_update": round(1e3 * seconds, 3),
                    "gflop_per_update": round(flops / 1e9, 4),
                    "precision": precision,
                    "matmul_gflops_float32": round(rates["float32"] / 1e9, 1),
                    "matmul_gflops_bf16": round(rates["bf16"] / 1e9, 1),
                    "floor_ms": round(1e3 * floor, 3),
                    "ratio_to_floor": round(seconds / floor, 2),
                    "ratio_to_float32_floor": round(seconds * rates["float32"] / flops, 2),
                }
                rows.append(row)
                print(
                    f"{task:<16}{scale:<7}{variant:<16}{precision:>10}{row['ms_per_update']:>10.2f}"
                    f"{row['gflop_per_update']:>9.3f}{row['floor_ms']:>10.2f}{row['ratio_to_floor']:>8.2f}"
                    f"{row['ratio_to_float32_floor']:>10.2f}",
                    flush=True,
                )
                agent.env.close()
    write_csv(Path(args.out), list(rows[0]), rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
