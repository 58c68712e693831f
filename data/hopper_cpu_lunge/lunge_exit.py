"""Does a run's overestimation on the lunge predict when it leaves it? Every Hopper run of data/, read again.

    python data/hopper_cpu_lunge/lunge_exit.py [--window 40000,80000] [--to-exit]

Before it hops, every Hopper run here lunges: a dive forward that falls after one to three hundred steps.
When a run leaves the lunge is taken as its first 10-episode evaluation at or above 2000 ("never" ranks
last). For each run of 200k steps or more with diagnostics, the median over the diagnostics inside a fixed
window of steps (default 40k to 80k, before all but two runs leave) of Q over the discounted Monte-Carlo
return of its greedy episodes, and of their length. Then Spearman's rank correlation between each median
and the exit step, for the quantile agents (rainbow and its variants) and the scalar ones (vanilla and
double) apart. A fixed window matters: over a window that ends at each run's own exit (`--to-exit`: from
the window's first step to the exit, or to 200k for a run that never leaves), early leavers are scored on
their early evaluations only, where Q runs higher in most runs.

Left out: runs resumed from 200k to 300k (hopper_cpu_extend_*: their first 200k steps are the runs they
were resumed from), Gaussian exploration (its values diverge: no lunge to leave), runs that leave before
the window ends, and runs without diagnostics.
"""

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from rbf_tutorial.run_dir import read_csv

DATA = Path(__file__).resolve().parent.parent
NEVER = 10**9


def runs():
    for root in sorted(DATA.glob("hopper_cpu_*/runs/*")):
        if "extend" in root.parent.parent.name or "gaussian" in root.name:
            continue
        if not (root / "diagnostics.csv").is_file() or not (root / "final_evaluation.json").is_file():
            continue
        config = json.loads((root / "config.json").read_text())
        if config["total_steps"] >= 200_000:
            yield root, config


def main(start: int, stop: int, to_exit: bool = False) -> None:
    rows = []
    for root, config in runs():
        evals = read_csv(root / "evaluations.csv")
        exit_step = next((int(e["step"]) for e in evals if e["mean_return"] >= 2000), NEVER)
        if exit_step <= stop:
            continue
        end = min(exit_step - 1, 200_000) if to_exit else stop
        window = [d for d in read_csv(root / "diagnostics.csv") if start <= d["step"] <= end]
        ratio = float(np.median([d["q_mean"] / d["mc_return_mean"] for d in window]))
        length = float(np.median([d["mean_length"] for d in window]))
        family = "quantile" if config["distributional"] else "scalar"
        final = json.loads((root / "final_evaluation.json").read_text())["final_mean_return"]
        rows.append((family, exit_step, ratio, length, final, f"{root.parent.parent.name}/{root.name}"))
    rows.sort(key=lambda r: (r[0], r[1], r[2]))
    shown_end = "each run's exit" if to_exit else f"{stop // 1000}k"
    print(f"window {start // 1000}k to {shown_end}: medians of Q / MC and greedy length")
    print("exit: the first evaluation at or above 2000")
    print(f"{'family':8s} {'exit':>6s} {'Q / MC':>6s} {'length':>6s} {'final':>7s}  run")
    for family, exit_step, ratio, length, final, name in rows:
        shown = "never" if exit_step == NEVER else f"{exit_step // 1000}k"
        print(f"{family:8s} {shown:>6s} {ratio:6.2f} {length:6.0f} {final:7.1f}  {name}")
    for family in ("quantile", "scalar"):
        group = [r for r in rows if r[0] == family]
        rho, p = spearmanr([r[2] for r in group], [r[1] for r in group])
        print(f"{family} agents, {len(group)} runs: Spearman rho(Q / MC, exit) = {rho:+.2f}, p = {p:.3f}")
        rho, p = spearmanr([r[3] for r in group], [r[1] for r in group])
        print(f"{family} agents, {len(group)} runs: Spearman rho(length, exit) = {rho:+.2f}, p = {p:.3f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--window", default="40000,80000", help="first and last step of the window")
    parser.add_argument("--to-exit", action="store_true", help="end each run's window at its own exit")
    args = parser.parse_args()
    start, stop = (int(x) for x in args.window.split(","))
    main(start, stop, args.to_exit)
