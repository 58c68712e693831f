"""The report's statistics against brute force: loops over pairs and a hand-written bootstrap."""

import numpy as np
import pytest

from rbf_tutorial.errors import ConfigError
from rbf_tutorial.stats import (
    iqm,
    mean_interval,
    probability_of_improvement,
    probability_of_improvement_interval,
    stratified_interval,
)

RNG = np.random.default_rng(7)
SCORES = {"a": RNG.normal(0, 1, 5), "b": RNG.normal(3, 2, 8), "c": RNG.normal(-1, 0.5, 6)}


def brute_iqm(x):
    x = np.sort(np.asarray(x, dtype=np.float64))
    cut = int(0.25 * len(x))  # trim_mean cuts floor(25%) from each end
    return x[cut : len(x) - cut].mean()


def test_iqm_is_the_mean_of_the_middle_half():
    for n in (4, 5, 8, 10, 13):
        x = RNG.normal(size=n)
        assert iqm(x) == pytest.approx(brute_iqm(x))
    assert iqm(np.array([0.0, 1, 2, 100])) == pytest.approx(1.5)  # the outlier is cut


def test_stratified_bootstrap_matches_a_brute_force_bootstrap():
    rng = np.random.default_rng(1)
    draws = []
    for _ in range(20_000):  # resample the seeds of each task separately, pool, take the IQM
        pooled = np.concatenate([rng.choice(s, size=len(s), replace=True) for s in SCORES.values()])
        draws.append(brute_iqm(pooled))
    low, high = np.percentile(draws, [2.5, 97.5])
    result = stratified_interval(SCORES, iqm, n_resamples=20_000, seed=0)
    assert result.value == pytest.approx(brute_iqm(np.concatenate(list(SCORES.values()))))
    width = high - low
    assert abs(result.low - low) < 0.05 * width and abs(result.high - high) < 0.05 * width
    assert result.low < result.value < result.high


def test_the_bootstrap_is_stratified_not_pooled():
    # Two tasks of very different scale: a pooled bootstrap would mix their counts and widen the
    # interval of the mean; the stratified one keeps 3 runs of each task in every resample.
    scores = {"low": [0.0, 0.1, 0.2], "high": [100.0, 100.1, 100.2]}
    result = stratified_interval(scores, np.mean, n_resamples=5000)
    assert result.high - result.low < 0.25
    assert result.value == pytest.approx(50.1)


def test_mean_interval_is_students_t():
    x = np.array([1.0, 2.0, 4.0, 7.0, 11.0])
    result = mean_interval(x)
    half = 2.7764451051977987 * x.std(ddof=1) / np.sqrt(5)  # t(0.975, 4 degrees of freedom)
    assert (result.low, result.value, result.high) == pytest.approx(
        (x.mean() - half, x.mean(), x.mean() + half)
    )
    assert mean_interval([3.0]).low == mean_interval([3.0]).high == 3.0


def test_probability_of_improvement_against_a_double_loop():
    x, y = RNG.normal(1, 1, 7), RNG.normal(0, 1, 9)
    y[:2] = x[:2]  # ties count one half
    brute = np.mean([1.0 if a > b else 0.5 if a == b else 0.0 for a in x for b in y])
    assert probability_of_improvement(x, y) == pytest.approx(brute)
    assert probability_of_improvement([2.0, 3.0], [0.0, 1.0]) == 1.0
    assert probability_of_improvement([0.0], [0.0]) == 0.5


def test_probability_of_improvement_interval_against_brute_force():
    x = {"a": RNG.normal(1, 1, 5), "b": RNG.normal(0.5, 1, 5)}
    y = {"a": RNG.normal(0, 1, 5), "b": RNG.normal(0.5, 1, 5)}

    def poi(xs, ys):
        return np.mean([1.0 if a > b else 0.5 if a == b else 0.0 for a in xs for b in ys])

    rng = np.random.default_rng(2)
    draws = []
    for _ in range(4000):
        draws.append(np.mean([poi(rng.choice(x[t], 5), rng.choice(y[t], 5)) for t in ("a", "b")]))
    low, high = np.percentile(draws, [2.5, 97.5])
    result = probability_of_improvement_interval(x, y, n_resamples=4000)
    assert result.value == pytest.approx(np.mean([poi(x[t], y[t]) for t in ("a", "b")]))
    assert abs(result.low - low) < 0.04 and abs(result.high - high) < 0.04


def test_bad_scores_are_named():
    with pytest.raises(ConfigError, match="at least one score"):
        stratified_interval({"a": []})
    with pytest.raises(ConfigError, match="finite"):
        stratified_interval([1.0, float("nan")])
    with pytest.raises(ConfigError, match="same tasks"):
        probability_of_improvement_interval({"a": [1.0]}, {"b": [0.0]})
