"""Training episodes against greedy ones: python episode_lengths.py [--edges 100000,180000] RUN_DIR ...

For each run and each stretch of steps (every 50k by default; `--edges` gives the boundaries instead, the
last stretch running to the end of the run): the epsilon of the behaviour policy at the end, the mean length
of the training episodes (episodes.csv, by the step they ended at) and how many of them lasted the full
1000 steps, and the mean length of the greedy diagnostic episodes (diagnostics.csv, `mean_length`, at the
evaluations in that stretch). An SB3 SAC run of benchmarks/sac_baseline.py has no epsilon and no
diagnostics: its training episodes only.
"""

import argparse
from pathlib import Path

from rbf_tutorial.run_dir import read_csv

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("runs", nargs="+", type=Path)
parser.add_argument("--edges", help="step boundaries, e.g. 100000,180000 (default: every 50k)")
args = parser.parse_args()
for root in args.runs:
    episodes = read_csv(root / "episodes.csv")
    greedy = read_csv(root / "diagnostics.csv") if (root / "diagnostics.csv").exists() else []
    end = max([int(episodes[-1]["step"]) + 1] + [int(g["step"]) for g in greedy])  # the last evaluation too
    edges = [int(e) for e in args.edges.split(",")] if args.edges else list(range(0, end, 50_000))
    print(root.name)
    for start, stop in zip(edges, [*edges[1:], end]):
        rows = [r for r in episodes if start <= r["step"] < stop]
        if not rows:
            continue
        lengths = [r["length"] for r in rows]
        evals = [r["mean_length"] for r in greedy if start < r["step"] <= stop]
        full = sum(n >= 1000 for n in lengths)
        print(
            f"  {start // 1000:3d}k-{-(-stop // 1000)}k: "
            + (f"epsilon {rows[-1]['epsilon']:.2f}, " if "epsilon" in rows[-1] else "")
            + f"training episodes {sum(lengths) / len(lengths):.0f} steps ({full} of {len(lengths)} full)"
            + (f", greedy {sum(evals) / len(evals):.0f}" if evals else "")
        )
