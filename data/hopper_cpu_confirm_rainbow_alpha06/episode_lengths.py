"""Training episodes against greedy ones: python episode_lengths.py RUN_DIR ...

For each run and each 50k steps: the epsilon of the behaviour policy at the end, the mean length of the
training episodes (episodes.csv) and how many of them lasted the full 1000 steps, and the mean length of
the greedy diagnostic episodes (diagnostics.csv, `mean_length`, at the evaluations in that stretch).
An SB3 SAC run of benchmarks/sac_baseline.py has no epsilon and no diagnostics: its training episodes only.
"""

import sys
from pathlib import Path

from rbf_tutorial.run_dir import read_csv

for root in map(Path, sys.argv[1:]):
    episodes = read_csv(root / "episodes.csv")
    greedy = read_csv(root / "diagnostics.csv") if (root / "diagnostics.csv").exists() else []
    print(root.name)
    for start in range(0, int(episodes[-1]["step"]), 50_000):
        rows = [r for r in episodes if start <= r["step"] < start + 50_000]
        lengths = [r["length"] for r in rows]
        evals = [r["mean_length"] for r in greedy if start < r["step"] <= start + 50_000]
        full = sum(n >= 1000 for n in lengths)
        print(
            f"  {start // 1000:3d}k-{start // 1000 + 50}k: "
            + (f"epsilon {rows[-1]['epsilon']:.2f}, " if "epsilon" in rows[-1] else "")
            + f"training episodes {sum(lengths) / len(lengths):.0f} steps ({full} of {len(lengths)} full)"
            + (f", greedy {sum(evals) / len(evals):.0f}" if evals else "")
        )
