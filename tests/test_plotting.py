import matplotlib
import numpy as np
import pytest

from rbf_tutorial.plotting import mean_and_ci, save_learning_curve
from rbf_tutorial.run_dir import EVAL_FIELDS, load_evaluations, write_csv


def test_mean_and_ci_against_the_formula():
    a = np.array([[1, 1.0], [2, 3.0], [3, 5.0]])
    b = np.array([[1, 3.0], [2, 5.0]])  # shorter: the common steps are kept
    steps, mean, half = mean_and_ci([a, b])
    np.testing.assert_array_equal(steps, [1, 2])
    np.testing.assert_allclose(mean, [2.0, 4.0])
    # Student's t with 1 degree of freedom: t_0.975 = 12.706
    np.testing.assert_allclose(half, 12.706204736 * np.std([1.0, 3.0], ddof=1) / np.sqrt(2))


def test_mean_and_ci_draws_a_measured_axis_at_the_seeds_mean():
    # against training hours: each seed's hours differ, the band is taken at equal evaluation indices
    a = np.array([[0.5, 1.0], [1.0, 3.0], [1.5, 5.0]])
    b = np.array([[0.7, 3.0], [1.6, 5.0]])
    hours, mean, _ = mean_and_ci([a, b])
    np.testing.assert_allclose(hours, [(0.5 + 0.7) / 2, (1.0 + 1.6) / 2])
    np.testing.assert_allclose(mean, [2.0, 4.0])


def test_learning_curve_png_leaves_the_backend_alone(tmp_path):
    rows = [dict.fromkeys(EVAL_FIELDS, 0) | {"step": s, "mean_return": -1000 + s} for s in (100, 200, 300)]
    write_csv(tmp_path / "evaluations.csv", EVAL_FIELDS, rows)
    backend = matplotlib.get_backend()
    path = save_learning_curve(load_evaluations(tmp_path), tmp_path / "curve.png", title="t")
    assert matplotlib.get_backend() == backend
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_iqm_and_ci_against_a_hand_bootstrap():
    from rbf_tutorial.plotting import iqm_and_ci

    rng = np.random.default_rng(3)
    returns = rng.normal(size=(8, 4))  # 8 seeds, 4 evaluations
    curves = [np.stack([[100.0, 200, 300, 400], r], 1) for r in returns]
    steps, middle, low, high = iqm_and_ci(curves, n_resamples=4000)
    np.testing.assert_array_equal(steps, [100, 200, 300, 400])
    # the IQM of 8 seeds: the mean of the middle 4 (sorted positions 2 to 5)
    np.testing.assert_allclose(middle, np.sort(returns, 0)[2:6].mean(0), rtol=1e-12)
    # a hand-written percentile bootstrap of the IQM over seeds, in a loop
    for k in range(4):
        draws = rng.integers(0, 8, size=(4000, 8))
        boot = [np.sort(returns[d, k])[2:6].mean() for d in draws]
        assert abs(low[k] - np.percentile(boot, 2.5)) < 0.1 and abs(high[k] - np.percentile(boot, 97.5)) < 0.1
        assert low[k] <= middle[k] <= high[k]
    same = [np.array([[1.0, 5.0], [2.0, 6.0]])] * 3  # identical seeds: no spread
    _, middle, low, high = iqm_and_ci(same)
    np.testing.assert_allclose([middle, low, high], [[5.0, 6.0]] * 3)


def test_plot_learning_curves_draws_the_iqm_band_and_refuses_other_centers():
    from matplotlib.figure import Figure

    from rbf_tutorial.plotting import iqm_and_ci, plot_learning_curves

    curves = [np.array([[1.0, r], [2.0, 2 * r]]) for r in (1.0, 2.0, 3.0, 10.0)]
    ax = plot_learning_curves({"a": curves}, ax=Figure().subplots(), center="iqm")
    _, middle, low, high = iqm_and_ci(curves)
    np.testing.assert_allclose(ax.lines[0].get_ydata(), middle)  # IQM of (1, 2, 3, 10): 2.5
    np.testing.assert_allclose(middle, [2.5, 5.0])
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert np.isclose(band.min(), low.min()) and np.isclose(band.max(), high.max())
    with pytest.raises(ValueError, match="center must be 'mean' or 'iqm'"):
        plot_learning_curves({"a": curves}, ax=Figure().subplots(), center="median")


def test_plot_learning_curves_leaves_out_the_bands_of_too_few_seeds():
    from matplotlib.figure import Figure

    from rbf_tutorial.plotting import plot_learning_curves

    two = [np.array([[1.0, 1.0], [2.0, 2.0]]), np.array([[1.0, 3.0], [2.0, 4.0]])]
    three = [*two, np.array([[1.0, 5.0], [2.0, 6.0]])]
    ax = plot_learning_curves({"two": two, "three": three}, ax=Figure().subplots(), band_min_seeds=3)
    assert len(ax.lines) == 2 and len(ax.collections) == 1  # both means, one band: the 3 seeds'
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    half = 4.302652730 * 2.0 / np.sqrt(3)  # t_0.975 with 2 degrees of freedom x std 2 / sqrt(3)
    np.testing.assert_allclose([band.min(), band.max()], [3.0 - half, 4.0 + half])  # the 3 seeds' band
