"""Plots of learning curves: mean and a 95% confidence band over seeds.

Curves are arrays [K, 2] of (step, mean greedy return); `run_dir.load_curves` reads them from run
directories. Nothing here reads or writes run files except the PNG it is asked to save.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def mean_and_ci(curves: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """curves: [K_i, 2] arrays of (step, return) -> (steps, mean, 95% half-width) on common steps.

    The half-width is Student's t: t_{0.975, n-1} * std / sqrt(n) over the n seeds (0 for one seed)."""
    length = min(len(c) for c in curves)
    steps = curves[0][:length, 0]
    values = np.stack([c[:length, 1] for c in curves])
    mean = values.mean(0)
    if len(curves) < 2:
        return steps, mean, np.zeros_like(mean)
    from scipy.stats import t

    half = t.ppf(0.975, len(curves) - 1) * values.std(0, ddof=1) / np.sqrt(len(curves))
    return steps, mean, half


def plot_learning_curves(
    curves: dict[str, list[np.ndarray]], title: str = "", ax=None, threshold: float | None = None
):
    """curves: label -> one [K, 2] array of (step, return) per seed. Returns the matplotlib Axes."""
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6, 4))
    for label, seeds in curves.items():
        seeds = [np.asarray(c).reshape(-1, 2) for c in seeds]
        seeds = [c for c in seeds if len(c)]
        if not seeds:
            continue
        steps, mean, half = mean_and_ci(seeds)
        ax.plot(steps, mean, label=f"{label} ({len(seeds)} seed{'s' if len(seeds) > 1 else ''})")
        ax.fill_between(steps, mean - half, mean + half, alpha=0.25)
    if threshold is not None:
        ax.axhline(threshold, color="grey", ls="--", lw=1, label=f"{threshold:g}")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean greedy evaluation return")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return ax


def save_learning_curve(curve: np.ndarray, path: str | os.PathLike, title: str = "") -> Path:
    """One run's curve [K, 2] of (step, return) as a PNG."""
    from matplotlib.figure import Figure  # no pyplot: leaves a notebook's inline backend alone

    fig = Figure(figsize=(6, 4))
    plot_learning_curves({"greedy evaluation": [curve]}, title=title, ax=fig.subplots())
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path
