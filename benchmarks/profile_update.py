"""Where the time of one update and of one acting step goes: torch.profiler over a few hundred calls.

    python benchmarks/profile_update.py [--cases Pendulum-v1:vanilla:cpu Pendulum-v1:rainbow:cpu]
        [--repeats 200] [--threads 1] [--precision auto] [--top 12]

For each case: an agent built from the preset (seed 0, a buffer of random transitions), a warm-up,
then `repeats` updates and `repeats` greedy `act` calls (the network's part of acting) under the
profiler. Operators are
grouped by name and ranked by self CPU time (time inside the operator, not its children); the
share of the profiled wall time that no operator accounts for is Python and dispatch overhead.
Then `repeats` steps of the training loop (act, env.step, observe, update; no logging), timed per
call. Writes data/benchmarks/profile.csv (every operator above 0.5% of its call, and the four
calls of a training step) and prints the top of each table.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch
from common import fill
from torch.profiler import ProfilerActivity, profile

from rbf_tutorial import RBFDQN, preset
from rbf_tutorial.run_dir import write_csv


def profiled(call, repeats: int) -> tuple[list, float, int]:
    """(per-operator averages, wall seconds per call, operator calls per call) of `repeats` calls."""
    for _ in range(5):
        call()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        start = time.perf_counter()
        for _ in range(repeats):
            call()
        wall = (time.perf_counter() - start) / repeats
    events = [e for e in prof.key_averages() if e.self_cpu_time_total > 0]
    # top-level operator calls (children of other aten ops excluded) = dispatcher round trips
    return events, wall, sum(e.count for e in events) // repeats


KINDS = {
    "matrix products": ("aten::addmm", "aten::mm", "aten::bmm", "aten::baddbmm"),
    "optimizer and Polyak": (
        "Optimizer.step#Adam.step",
        "Optimizer.zero_grad#Adam.zero_grad",
        "aten::_fused_adam_",
        "aten::lerp_",
        "aten::_foreach_lerp_",
    ),
    "copies and conversions": ("aten::copy_", "aten::_to_copy", "aten::to", "aten::clone", "aten::cat"),
    "random draws (dropout)": ("aten::uniform_", "aten::bernoulli_", "aten::normal_"),
}


def kind_of(operator: str) -> str:
    for kind, names in KINDS.items():
        if operator in names:
            return kind
    return "other operators (elementwise, reductions)"


def step_breakdown(agent, steps: int) -> dict[str, float]:
    """Milliseconds per training step in each of its four calls, the trainer's loop without logs."""
    parts = dict.fromkeys(("env.step", "agent.act", "agent.observe", "agent.update"), 0.0)
    obs, _ = agent.env.reset(seed=agent.begin_episode())
    for _ in range(steps):
        t0 = time.perf_counter()
        action = agent.act(obs)
        t1 = time.perf_counter()
        next_obs, reward, terminated, truncated, _ = agent.env.step(action)
        t2 = time.perf_counter()
        agent.observe(obs, action, reward, next_obs, terminated, truncated)
        t3 = time.perf_counter()
        agent.update()
        t4 = time.perf_counter()
        for name, seconds in zip(parts, (t2 - t1, t1 - t0, t3 - t2, t4 - t3)):
            parts[name] += seconds
        obs = agent.env.reset(seed=agent.begin_episode())[0] if terminated or truncated else next_obs
    return {name: 1e3 * seconds / steps for name, seconds in parts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--cases", nargs="+", default=["Pendulum-v1:vanilla:cpu", "Pendulum-v1:rainbow:cpu"])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--precision", default="auto", choices=["auto", "float32", "bf16"])
    parser.add_argument("--top", type=int, default=12)
    parser.add_argument("--out", default="data/benchmarks/profile.csv")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for case in args.cases:
        task, variant, scale = case.split(":")
        config = dataclasses.replace(preset(task, variant, scale), matmul_precision=args.precision)
        agent = RBFDQN(config, seed=0, device="cpu")
        fill(agent, 2 * config.batch_size + config.n_step)
        obs = np.asarray(agent.env.reset(seed=0)[0], dtype=np.float32)
        # acting's network cost: the greedy action (explore=False; early in a run most exploring
        # actions are uniform draws that skip the network)
        for what, call in (("update", agent.update), ("act", lambda: agent.act(obs, explore=False))):
            events, wall, n_ops = profiled(call, args.repeats)
            total_us = wall * 1e6
            in_ops = sum(e.self_cpu_time_total for e in events) / args.repeats
            print(
                f"\n{case} {what}: {wall * 1e3:.3f} ms per call, {n_ops} operator calls, "
                f"{100 * in_ops / total_us:.0f}% of it inside operators ({args.threads} thread(s), "
                f"matmul precision {agent.online.precision})"
            )
            print(f"  {'operator':<44}{'us/call':>9}{'share':>8}{'calls':>7}")
            ranked = sorted(events, key=lambda e: -e.self_cpu_time_total)
            for e in ranked:
                us = e.self_cpu_time_total / args.repeats
                share = us / total_us
                if share >= 0.005:
                    rows.append(
                        {
                            "case": case,
                            "what": what,
                            "threads": args.threads,
                            "precision": agent.online.precision,
                            "operator": e.key,
                            "us_per_call": round(us, 1),
                            "share": round(share, 4),
                            "calls_per_call": round(e.count / args.repeats, 2),
                            "ms_per_call_total": round(wall * 1e3, 3),
                        }
                    )
            kinds: dict[str, float] = {}
            for e in events:
                kinds[kind_of(e.key)] = kinds.get(kind_of(e.key), 0.0) + e.self_cpu_time_total / args.repeats
            kinds["Python and dispatch (outside operators)"] = total_us - in_ops
            print("  by kind: " + ", ".join(f"{k} {100 * us / total_us:.0f}%" for k, us in kinds.items()))
            for kind, us in kinds.items():
                rows.append(
                    {
                        "case": case,
                        "what": f"{what} by kind",
                        "threads": args.threads,
                        "precision": agent.online.precision,
                        "operator": kind,
                        "us_per_call": round(us, 1),
                        "share": round(us / total_us, 4),
                        "calls_per_call": "",
                        "ms_per_call_total": round(wall * 1e3, 3),
                    }
                )
            for e in ranked[: args.top]:
                us = e.self_cpu_time_total / args.repeats
                print(f"  {e.key:<44}{us:>9.1f}{100 * us / total_us:>7.1f}%{e.count / args.repeats:>7.1f}")
            rows.append(
                {
                    "case": case,
                    "what": what,
                    "threads": args.threads,
                    "precision": agent.online.precision,
                    "operator": "(outside operators: Python, dispatch)",
                    "us_per_call": round(total_us - in_ops, 1),
                    "share": round(1 - in_ops / total_us, 4),
                    "calls_per_call": n_ops,
                    "ms_per_call_total": round(wall * 1e3, 3),
                }
            )
        breakdown = step_breakdown(agent, args.repeats)
        total = sum(breakdown.values())
        print(
            f"\n{case} one training step: {total:.2f} ms = "
            + ", ".join(f"{name} {ms:.2f}" for name, ms in breakdown.items())
        )
        for name, ms in breakdown.items():
            rows.append(
                {
                    "case": case,
                    "what": "training step",
                    "threads": args.threads,
                    "precision": agent.online.precision,
                    "operator": name,
                    "us_per_call": round(1e3 * ms, 1),
                    "share": round(ms / total, 4),
                    "calls_per_call": 1,
                    "ms_per_call_total": round(total, 3),
                }
            )
        agent.env.close()
    write_csv(Path(args.out), list(rows[0]), rows)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
