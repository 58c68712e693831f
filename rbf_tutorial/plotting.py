"""Plots of learning curves: mean (or interquartile mean) and a 95% confidence band over seeds.

Curves are arrays [K, 2] of (step, mean greedy return); `run_dir.load_curves` reads them from run
directories. The first column may be anything measured at each evaluation, training hours for example:
the seeds are then averaged at equal evaluation indices and drawn at the seeds' mean of that column.
Nothing here reads or writes run files except the PNG it is asked to save.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def mean_and_ci(curves: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """curves: [K_i, 2] arrays of (step, return) -> (steps, mean, 95% half-width) on common steps.

    The half-width is Student's t: t_{0.975, n-1} * std / sqrt(n) over the n seeds (0 for one seed).
    `steps` is the seeds' mean of the first column over the first min K_i evaluations (the steps
    themselves when every seed evaluates at the same steps)."""
    length = min(len(c) for c in curves)
    steps = np.mean([c[:length, 0] for c in curves], axis=0)
    values = np.stack([c[:length, 1] for c in curves])
    mean = values.mean(0)
    if len(curves) < 2:
        return steps, mean, np.zeros_like(mean)
    from scipy.stats import t

    half = t.ppf(0.975, len(curves) - 1) * values.std(0, ddof=1) / np.sqrt(len(curves))
    return steps, mean, half


def iqm_and_ci(
    curves: list[np.ndarray], n_resamples: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """curves: [K_i, 2] arrays of (step, return) -> (steps, IQM, low, high) on common steps: at each
    step the interquartile mean over seeds with a bootstrap 95% percentile interval over seeds
    (`stats.stratified_interval`, one stratum), as Agarwal et al. (2021) draw them. `steps` as in
    `mean_and_ci`."""
    from .stats import stratified_interval

    length = min(len(c) for c in curves)
    steps = np.mean([c[:length, 0] for c in curves], axis=0)
    values = np.stack([c[:length, 1] for c in curves])  # [seeds, K]
    intervals = [stratified_interval(values[:, k], n_resamples=n_resamples, seed=seed) for k in range(length)]
    return (
        steps,
        np.array([i.value for i in intervals]),
        np.array([i.low for i in intervals]),
        np.array([i.high for i in intervals]),
    )


def plot_learning_curves(
    curves: dict[str, list[np.ndarray]],
    title: str = "",
    ax=None,
    threshold: float | None = None,
    center: str = "mean",
    band_min_seeds: int = 1,
):
    """curves: label -> one [K, 2] array of (step, return) per seed (or of (training hours, return),
    any measured x: see the module's docstring). Returns the matplotlib Axes.

    center: 'mean' (band: Student-t 95% interval) or 'iqm' (interquartile mean, band: bootstrap 95%
    interval over seeds). band_min_seeds: draw a label's band only with at least that many seeds (with
    2 seeds the t factor is 12.7 and the band says little)."""
    if center not in ("mean", "iqm"):
        raise ValueError(f"center must be 'mean' or 'iqm', got {center!r}")
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6, 4))
    for label, seeds in curves.items():
        seeds = [np.asarray(c).reshape(-1, 2) for c in seeds]
        seeds = [c for c in seeds if len(c)]
        if not seeds:
            continue
        if center == "iqm":
            steps, middle, low, high = iqm_and_ci(seeds)
        else:
            steps, middle, half = mean_and_ci(seeds)
            low, high = middle - half, middle + half
        ax.plot(steps, middle, label=f"{label} ({len(seeds)} seed{'s' if len(seeds) > 1 else ''})")
        if len(seeds) >= band_min_seeds:
            ax.fill_between(steps, low, high, alpha=0.25)
    if threshold is not None:
        ax.axhline(threshold, color="grey", ls="--", lw=1, label=f"{threshold:g}")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(("IQM over seeds of the " if center == "iqm" else "") + "mean greedy evaluation return")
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
