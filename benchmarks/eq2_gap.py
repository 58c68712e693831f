"""Measurement: the eq. 2 gap max_a Q(s, a) - max_i Q(s, a_i) in two action dimensions (DESIGN.md §2).

    python benchmarks/eq2_gap.py            # about a minute on one core; writes data/benchmarks/eq2_gap.csv

For 50 states with 25 centroids each, on a 5 x 5 lattice of spacing 1 over [-2, 2]^2 and at uniform
random places in the same square, with standard normal values (float64, seed 0), the gap between
the maximum of Q over a 251 x 251 grid of [-2.5, 2.5]^2 (plus the centroids themselves) and the best
centroid's Q, for a range of beta: with the exact distance of eq. 1, and with the library's kernel
(the distance smoothed by 1e-7 under the square root, `rbf.DISTANCE_EPS`). The worst gap over the
states is printed and written.
"""

from __future__ import annotations

from pathlib import Path

import torch

from rbf_tutorial.rbf import greedy_action, rbf_q
from rbf_tutorial.run_dir import write_csv

BETAS = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)


def q_exact(centroids, values, actions, beta):
    """Eq. 1 with the exact distance: [B, N, A], [B, N], [B, M, A] -> [B, M]."""
    distances = (actions[:, :, None, :] - centroids[:, None, :, :]).pow(2).sum(-1).sqrt()
    return (torch.softmax(-beta * distances, -1) * values[:, None, :]).sum(-1)


def worst_gaps(centroids, values, grid, beta, chunk=10):
    exact, library = [], []
    for k in range(0, len(centroids), chunk):
        c, v = centroids[k : k + chunk].contiguous(), values[k : k + chunk]
        candidates = torch.cat([grid.expand(len(c), -1, -1), c], 1)
        exact.append(q_exact(c, v, candidates, beta).max(1).values - q_exact(c, v, c, beta).max(1).values)
        _, best, _ = greedy_action(c, v, beta)
        library.append(rbf_q(c, v, candidates, beta).max(1).values - best)
    return float(torch.cat(exact).max()), float(torch.cat(library).max())


def main() -> None:
    torch.set_num_threads(1)
    generator = torch.Generator().manual_seed(0)
    n_states = 50
    values = torch.randn(n_states, 25, generator=generator, dtype=torch.float64)
    axis = torch.linspace(-2.5, 2.5, 251, dtype=torch.float64)
    grid = torch.stack(torch.meshgrid(axis, axis, indexing="xy"), -1).view(1, -1, 2)
    side = torch.linspace(-2, 2, 5, dtype=torch.float64)
    lattice = torch.stack(torch.meshgrid(side, side, indexing="xy"), -1).view(1, 25, 2)
    lattice = lattice.expand(n_states, -1, -1)
    random = torch.rand(n_states, 25, 2, generator=generator, dtype=torch.float64) * 4 - 2
    rows = []
    for name, centroids in (("lattice", lattice), ("random", random)):
        for beta in BETAS:
            exact, library = worst_gaps(centroids, values, grid, beta)
            rows.append({"centroids": name, "beta": beta, "exact_gap": exact, "library_gap": library})
            print(f"{name:8s} beta {beta:5.1f}: worst gap, exact {exact:.2e}, library kernel {library:.2e}")
    out = Path(__file__).resolve().parent.parent / "data" / "benchmarks" / "eq2_gap.csv"
    write_csv(out, ["centroids", "beta", "exact_gap", "library_gap"], rows)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
