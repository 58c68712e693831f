"""The table of runs continued from 200k to 300k steps, from their CSVs (README: "How the table was read").

    python data/hopper_cpu_extend_rainbow_float32/table.py [RUNS_FOLDER [BEFORE_FOLDER]]

RUNS_FOLDER holds the continued run directories (default: this folder's runs/), BEFORE_FOLDER the same
runs as they stood at 200k (default: ../hopper_cpu_confirm_rainbow_float32_more/runs/). Per seed: the
100-episode finals at 200k and at 300k, the 10-episode evaluations after 200k, the best and last over the
whole run, and, from the diagnostics after 200k, the mean greedy episode length, Q over the discounted
Monte-Carlo return and the share of centroid coordinates on an action bound.
"""

import json
import sys
from pathlib import Path

from rbf_tutorial.run_dir import read_csv

HERE = Path(__file__).resolve().parent


def main(root: Path, before_root: Path) -> None:
    for run in sorted(root.glob("Hopper-v5_*")):
        seed = run.name.rsplit("_seed", 1)[1]
        before = json.loads((before_root / run.name / "final_evaluation.json").read_text())
        evals = read_csv(run / "evaluations.csv")
        fin = run / "final_evaluation.json"
        after = json.loads(fin.read_text()) if fin.is_file() else None
        late = [e for e in evals if e["step"] > 200_000]
        best = max(evals, key=lambda e: e["mean_return"])
        diag = [d for d in read_csv(run / "diagnostics.csv") if d["step"] > 200_000]
        line = f"seed {seed}: 200k {before['final_mean_return']:.1f} +- {before['final_std_return']:.1f}"
        if after and after["steps"] == 300_000:
            line += (
                f"; 300k {after['final_mean_return']:.1f} +- {after['final_std_return']:.1f} "
                f"(train {after['train_seconds']:.0f} s, wall {after['wall_seconds']:.0f} s)"
            )
        print(line)
        print("  evaluations after 200k:", ", ".join(f"{e['mean_return']:.0f}" for e in late))
        last_over_best = evals[-1]["mean_return"] / best["mean_return"]
        print(f"  best {best['mean_return']:.0f} at {best['step']:.0f}; last / best {last_over_best:.2f}")
        print("  greedy length:", ", ".join(f"{d['mean_length']:.0f}" for d in diag))
        print("  Q / MC:", ", ".join(f"{d['q_mean'] / d['mc_return_mean']:.2f}" for d in diag))
        print("  on bounds:", ", ".join(f"{d['centroids_on_bounds']:.2f}" for d in diag))


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) > 2 or any(a.startswith("-") for a in args):
        sys.exit(__doc__)
    runs = Path(args[0]) if args else HERE / "runs"
    default_before = HERE.parent / "hopper_cpu_confirm_rainbow_float32_more" / "runs"
    before = Path(args[1]) if len(args) > 1 else default_before
    main(runs, before)
