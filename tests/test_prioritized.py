import numpy as np
import pytest

from rbf_tutorial.prioritized import PrioritizedReplay
from rbf_tutorial.schedules import annealed_beta


def filled(n=20, capacity=32, alpha=0.6, seed=0):
    buf = PrioritizedReplay(capacity, 2, 1, np.random.default_rng(seed), alpha=alpha, eps=1e-6)
    for i in range(n):
        buf.add(np.full(2, i), np.array([0.1 * i]), float(i), np.full(2, i + 1), False)
    return buf


def test_new_transitions_enter_at_max_priority():
    buf = filled(4)
    np.testing.assert_allclose(buf.tree[np.arange(4)], 1.0)
    buf.update_priorities(np.array([1]), np.array([5.0]))
    buf.add(np.zeros(2), np.zeros(1), 0.0, np.zeros(2), False)
    assert buf.max_priority == pytest.approx(5.0 + 1e-6)
    assert buf.tree[4] == pytest.approx((5.0 + 1e-6) ** 0.6)


def test_importance_weights_against_formula():
    buf = filled(20, alpha=0.6)
    priorities = np.linspace(0.1, 3.0, 20)
    buf.update_priorities(np.arange(20), priorities)
    batch = buf.sample(64, beta=0.7)
    p = (priorities + 1e-6) ** 0.6
    prob = p[batch.indices] / p.sum()
    w = (20 * prob) ** -0.7
    np.testing.assert_allclose(batch.weights, w / w.max(), rtol=1e-5)
    assert batch.weights.max() == pytest.approx(1.0)
    # the stored fields come back for the sampled indices
    np.testing.assert_allclose(batch.rewards, batch.indices.astype(np.float32))
    np.testing.assert_allclose(batch.next_obs[:, 0], batch.indices + 1)


def test_beta_annealing_endpoints():
    assert annealed_beta(0, 1000, 0.4, 1.0) == pytest.approx(0.4)
    assert annealed_beta(500, 1000, 0.4, 1.0) == pytest.approx(0.7)
    assert annealed_beta(1000, 1000, 0.4, 1.0) == pytest.approx(1.0)
    assert annealed_beta(5000, 1000, 0.4, 1.0) == pytest.approx(1.0)


def test_seeded_sampling_is_reproducible_and_state_round_trips():
    a, b = filled(seed=7), filled(seed=7)
    np.testing.assert_array_equal(a.sample(16).indices, b.sample(16).indices)
    a.update_priorities(np.arange(5), np.arange(5.0))
    c = PrioritizedReplay(32, 2, 1, np.random.default_rng(0), alpha=0.6)
    c.load_state_dict(a.state_dict())
    np.testing.assert_allclose(c.tree[np.arange(20)], a.tree[np.arange(20)])
    assert c.tree.total == pytest.approx(a.tree.total) and c.max_priority == a.max_priority


def test_high_priority_is_sampled_more():
    buf = filled(10, alpha=1.0)
    buf.update_priorities(np.arange(10), np.r_[np.full(9, 1.0), 91.0])
    idx = np.concatenate([buf.sample(100).indices for _ in range(20)])
    assert 0.85 < np.mean(idx == 9) < 0.95  # expected 91 / 100
