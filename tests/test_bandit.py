import dataclasses
import json

import matplotlib
import numpy as np
import pytest

from rbf_tutorial import bandit


def test_exact_expectations_at_the_probe_points():
    # paper sec. 4.1 (DESIGN.md §6), with the real cube root: 0.946, 1.167, 1.322
    expected = [np.mean([np.sin(x * x + y * y), 2.0, np.cbrt(x / 10) + 1.5]) for x, y in bandit.PROBE_POINTS]
    got = [float(bandit.expected_reward(x, y)) for x, y in bandit.PROBE_POINTS]
    np.testing.assert_allclose(got, expected)
    np.testing.assert_allclose(got, [0.946, 1.167, 1.322], atol=5e-4)
    assert np.cbrt(-0.18) < 0  # the real cube root, negative for x < 0


def test_rewards_come_from_the_three_components_equally_often():
    rng = np.random.default_rng(0)
    actions = np.tile([[-1.8, 0.0]], (30_000, 1))
    rewards = bandit.sample_rewards(actions, rng)
    components = bandit.reward_components(-1.8, 0.0)
    which = np.argmin(np.abs(rewards[:, None] - components[None]), axis=1)
    np.testing.assert_allclose(rewards, components[which])
    counts = np.bincount(which, minlength=3)
    chi2 = ((counts - 10_000) ** 2 / 10_000).sum()
    assert chi2 < 13.8  # 0.999 quantile, 2 degrees of freedom


def test_quick_run_writes_its_files_and_leaves_the_plot_backend_alone(tmp_path, monkeypatch):
    small = dataclasses.replace(bandit.BANDIT_SCALES["quick"], updates=150, n_samples=2000)
    monkeypatch.setitem(bandit.BANDIT_SCALES, "quick", small)
    backend = matplotlib.get_backend()
    summary = bandit.run("quick", tmp_path)
    assert matplotlib.get_backend() == backend
    for name in ("quantiles.csv", "summary.json", "figure3_quantile_histograms.png", "scalar_mean_grid.csv"):
        assert (tmp_path / name).is_file()
    assert json.loads((tmp_path / "summary.json").read_text())["exact_means_at_probes"] == pytest.approx(
        summary["exact_means_at_probes"]
    )
    assert np.loadtxt(tmp_path / "quantiles.csv", delimiter=",", skiprows=1).shape == (small.n_quantiles, 3)
    with pytest.raises(ValueError, match="unknown scale"):
        bandit.run("huge", tmp_path)


@pytest.mark.slow
def test_distributional_head_learns_the_modes():
    settings = dataclasses.replace(bandit.BANDIT_SCALES["quick"], updates=1500)
    net, _ = bandit.train(settings, distributional=True, seed=0)
    quantiles = bandit.learned_quantiles(net)[1]  # at (0, 0): modes 0, 1.5, 2
    share = [np.mean(np.abs(quantiles - m) < 0.25) for m in (0.0, 1.5, 2.0)]
    assert min(share) > 0.2, share
    assert abs(quantiles.mean() - 7 / 6) < 0.1
