"""Statistics for reporting runs over seeds: interquartile mean, stratified bootstrap intervals, and
the probability of improvement (Agarwal et al. 2021, "Deep RL at the edge of the statistical
precipice"), on scipy.stats.

Scores come grouped by task: `{task: [score of seed 0, seed 1, ...]}` (or a single list). A
stratified bootstrap resamples the seeds of each task separately, so that every resample keeps the
same number of runs per task; scipy's `bootstrap` does exactly that when it is given one sample per
task (unpaired samples are resampled independently).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from .errors import ConfigError


@dataclass(frozen=True)
class Interval:
    """A point estimate with a confidence interval [low, high]."""

    value: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.value:.1f} [{self.low:.1f}, {self.high:.1f}]"


def iqm(scores: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50% of scores (scipy.stats.trim_mean at 25%)."""
    return stats.trim_mean(scores, 0.25, axis=axis)


def _strata(scores: Mapping[str, Sequence[float]] | Sequence[float]) -> list[np.ndarray]:
    groups = list(scores.values()) if isinstance(scores, Mapping) else [scores]
    arrays = [np.asarray(g, dtype=np.float64).ravel() for g in groups]
    if not arrays or any(a.size == 0 for a in arrays):
        raise ConfigError("scores must hold at least one score per task")
    if any(not np.all(np.isfinite(a)) for a in arrays):
        raise ConfigError(f"scores must be finite numbers, got {arrays}")
    return arrays


def stratified_interval(
    scores: Mapping[str, Sequence[float]] | Sequence[float],
    statistic: Callable[[np.ndarray], np.ndarray] = iqm,
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> Interval:
    """statistic of all scores pooled, with a percentile interval from a stratified bootstrap.

    statistic: pooled scores [..., n] -> [...] (vectorised over the leading axes), e.g. iqm or np.mean.
    With one score in every task there is nothing to resample: the interval is the point.
    """

    def pooled_statistic(*samples, axis=-1):
        return statistic(np.concatenate(samples, axis=axis), axis=axis)

    return _percentile_interval(_strata(scores), pooled_statistic, confidence, n_resamples, seed)


def _percentile_interval(samples, statistic, confidence, n_resamples, seed) -> Interval:
    """statistic(*samples) with a percentile interval from resampling each sample separately;
    with one score in every sample there is nothing to resample: the interval is the point."""
    value = float(statistic(*samples))
    if all(s.size == 1 for s in samples):
        return Interval(value, value, value)
    result = stats.bootstrap(
        samples,
        statistic,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    return Interval(value, float(result.confidence_interval.low), float(result.confidence_interval.high))


def mean_interval(scores: Sequence[float], confidence: float = 0.95) -> Interval:
    """Mean with the Student-t interval mean +- t * std / sqrt(n) (the paper's shaded bands)."""
    x = _strata(scores)[0]
    mean = float(x.mean())
    if x.size < 2:
        return Interval(mean, mean, mean)
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))
    return Interval(mean, mean - half, mean + half)


def probability_of_improvement(x: Sequence[float], y: Sequence[float]) -> float:
    """P(X > Y) for a run X of one variant and a run Y of another, ties counting one half:
    the Mann-Whitney U statistic divided by the number of pairs."""
    x, y = _strata(x)[0], _strata(y)[0]
    return float(stats.mannwhitneyu(x, y, alternative="two-sided").statistic / (x.size * y.size))


def probability_of_improvement_interval(
    x: Mapping[str, Sequence[float]],
    y: Mapping[str, Sequence[float]],
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> Interval:
    """The mean over tasks of P(X > Y) on each task, with a stratified bootstrap interval
    (the seeds of X and of Y resampled separately within each task)."""
    tasks = list(x)
    if set(tasks) != set(y):
        raise ConfigError(f"x and y must hold the same tasks, got {sorted(x)} and {sorted(y)}")
    samples = [a for task in tasks for a in (_strata(x[task])[0], _strata(y[task])[0])]

    def average_poi(*arrays, axis=-1):
        values = []
        for xs, ys in zip(arrays[0::2], arrays[1::2]):
            greater = (xs[..., :, None] > ys[..., None, :]).mean(axis=(-2, -1))
            ties = (xs[..., :, None] == ys[..., None, :]).mean(axis=(-2, -1))
            values.append(greater + 0.5 * ties)
        return np.mean(values, axis=0)

    return _percentile_interval(samples, average_poi, confidence, n_resamples, seed)
