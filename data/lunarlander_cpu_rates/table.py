"""The columns of the LunarLander tables, from each run directory's CSVs.

    python data/lunarlander_cpu_rates/table.py RUN_DIR [RUN_DIR ...]

Per run: the 100-episode final (and its training and wall seconds), the evaluation at 50k, the best
and the last 10-episode evaluation, the first evaluation at or above 200 and how many are, and, from
the diagnostics from 50k steps on, the median of Q minus the discounted Monte-Carlo return and the
median greedy episode length. Used by this folder's README and by ../lunarlander_cpu_sweep/README.md.
"""

import json
import statistics
import sys
from pathlib import Path

from rbf_tutorial.run_dir import read_csv


def median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def main(run_dirs: list[str]) -> None:
    if not run_dirs:
        sys.exit(__doc__)
    for d in map(Path, run_dirs):
        cfg = json.loads((d / "config.json").read_text())
        fin = d / "final_evaluation.json"
        f = json.loads(fin.read_text()) if fin.is_file() else None
        evals = read_csv(d / "evaluations.csv")
        diag = read_csv(d / "diagnostics.csv")
        at_50k = next((r["mean_return"] for r in evals if r["step"] == 50_000), float("nan"))
        best = max(evals, key=lambda r: r["mean_return"])
        above = [int(r["step"]) for r in evals if r["mean_return"] >= 200]
        late = [r for r in diag if r["step"] >= 50_000]
        gap = median([r["q_mean"] - r["mc_return_mean"] for r in late])
        length = median([r["mean_length"] for r in late])
        final = (
            f"{f['final_mean_return']:.1f} +- {f['final_std_return']:.1f} "
            f"(train {f['train_seconds']:.0f} s, wall {f['wall_seconds']:.0f} s)"
            if f
            else "unfinished"
        )
        seed = d.name.rsplit("_seed", 1)[-1]
        print(
            f"{cfg['variant']} seed {seed} lr {cfg['lr']} lr_location {cfg['lr_location']}: "
            f"final {final}; at 50k {at_50k:.0f}; best {best['mean_return']:.0f} at {best['step']:.0f}, "
            f"last {evals[-1]['mean_return']:.0f}; first >= 200 at {above[0] if above else 'never'}, "
            f"{len(above)}/{len(evals)} evaluations >= 200; Q - MC median from 50k {gap:.1f}; "
            f"greedy length median from 50k {length:.0f}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
