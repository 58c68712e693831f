import numpy as np
import pytest

from rbf_tutorial.sum_tree import SumTree


@pytest.mark.parametrize("capacity", [1, 5, 8, 13])
def test_totals_and_inner_nodes_after_updates(capacity):
    tree = SumTree(capacity)
    rng = np.random.default_rng(0)
    reference = np.zeros(capacity)
    for _ in range(50):
        idx = rng.integers(0, capacity, size=rng.integers(1, 4))
        pri = rng.random(idx.size) * 5
        tree.update(idx, pri)
        for i, p in zip(idx, pri):  # a loop: the last write of a repeated index wins
            reference[i] = p
        assert tree.total == pytest.approx(reference.sum(), rel=1e-12)
        np.testing.assert_allclose(tree[np.arange(capacity)], reference)
    for node in range(1, tree.leaf_offset):  # every inner node is the sum of its children
        assert tree.tree[node] == pytest.approx(tree.tree[2 * node] + tree.tree[2 * node + 1])


def test_find_against_cumulative_sum():
    tree = SumTree(6)
    pri = np.array([0.5, 0.0, 2.0, 1.0, 0.25, 3.0])
    tree.update(np.arange(6), pri)
    edges = np.cumsum(pri)
    values = np.linspace(0, pri.sum() - 1e-9, 997)
    expected = np.searchsorted(edges, values, side="right")
    np.testing.assert_array_equal(tree.find(values), expected)
    assert 1 not in tree.find(values)  # zero priority is never drawn
    assert tree.find(np.array([pri.sum() * (1 + 1e-12)]))[0] == 5  # round-off stays on a full leaf


def test_sampling_frequencies_match_priorities_chi_square():
    capacity = 10
    pri = np.arange(1, capacity + 1, dtype=float)
    tree = SumTree(capacity)
    tree.update(np.arange(capacity), pri)
    rng = np.random.default_rng(123)
    counts = np.zeros(capacity)
    for _ in range(200):
        counts += np.bincount(tree.sample(100, rng), minlength=capacity)
    expected = pri / pri.sum() * counts.sum()
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 27.88  # the 0.999 quantile of chi-square with 9 degrees of freedom


def test_partially_filled_tree_never_returns_empty_slots():
    tree = SumTree(100)
    tree.update(np.arange(7), np.ones(7))
    idx = tree.sample(10_000, np.random.default_rng(0))
    assert idx.max() < 7


def test_bad_input():
    tree = SumTree(4)
    with pytest.raises(ValueError, match="non-negative"):
        tree.update([0], [-1.0])
    with pytest.raises(ValueError, match=r"\[0, 4\)"):
        tree.update([4], [1.0])
    with pytest.raises(ValueError, match="zero"):
        tree.sample(2, np.random.default_rng(0))
