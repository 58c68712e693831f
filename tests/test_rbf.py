import math

import numpy as np
import pytest
import torch

from rbf_tutorial.rbf import DISTANCE_EPS, greedy_action, q_at_centroids, rbf_q, rbf_weights


def brute_weights(centroids, actions, beta):
    """Eq. 1 with Python loops in float64."""
    B, N, A = centroids.shape
    M = actions.shape[1]
    out = np.zeros((B, M, N))
    for b in range(B):
        for m in range(M):
            logits = []
            for i in range(N):
                sq = sum((float(actions[b, m, k]) - float(centroids[b, i, k])) ** 2 for k in range(A))
                logits.append(-beta * math.sqrt(sq + DISTANCE_EPS))
            top = max(logits)
            exps = [math.exp(x - top) for x in logits]
            for i in range(N):
                out[b, m, i] = exps[i] / sum(exps)
    return out


def test_weights_match_brute_force_and_sum_to_one():
    centroids, actions = torch.randn(3, 7, 2), torch.randn(3, 5, 2)
    w = rbf_weights(centroids, actions, beta=1.7)
    np.testing.assert_allclose(w.numpy(), brute_weights(centroids, actions, 1.7), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(w.sum(-1).numpy(), np.ones((3, 5)), atol=1e-6)


def _direct_q64(centroids, values, actions, beta):
    diff = actions.unsqueeze(2) - centroids.unsqueeze(1)  # [B, M, N, A] in float64
    dist = torch.sqrt((diff**2).sum(-1) + DISTANCE_EPS)
    w = torch.softmax(-beta * dist, -1)
    return (w * values.unsqueeze(1)).sum(-1)


def test_gradients_match_float64_reference():
    c = torch.randn(2, 6, 3, dtype=torch.float64)
    v = torch.randn(2, 6, dtype=torch.float64)
    a = torch.randn(2, 4, 3, dtype=torch.float64)
    ref = [t.clone().requires_grad_() for t in (c, v, a)]
    _direct_q64(*ref[:2], ref[2], 0.8).sum().backward()
    ours = [t.float().requires_grad_() for t in (c, v, a)]
    rbf_q(ours[0], ours[1], ours[2], 0.8).sum().backward()
    for r, o in zip(ref, ours):
        np.testing.assert_allclose(o.grad.numpy(), r.grad.numpy(), rtol=1e-3, atol=1e-4)


def test_gradient_finite_with_action_on_a_centroid():
    c = torch.randn(1, 4, 2)
    a = c[:, :1].clone().requires_grad_()  # exactly on centroid 0
    c = c.requires_grad_()
    v = torch.randn(1, 4, requires_grad=True)
    rbf_q(c, v, a, 5.0).sum().backward()
    for t in (a, c, v):
        assert torch.isfinite(t.grad).all()
    # The float64 direct formula agrees on the value at the centroid.
    ref = _direct_q64(c.double(), v.double(), a.double(), 5.0)
    assert abs(float(rbf_q(c, v, a, 5.0).detach()) - float(ref.detach())) < 1e-4


def test_rbf_q_scalar_and_quantiles_against_loops():
    c, a = torch.randn(2, 5, 2), torch.randn(2, 3, 2)
    v, z = torch.randn(2, 5), torch.randn(2, 5, 4)
    w = brute_weights(c, a, 2.0)
    q_ref = np.einsum("bmn,bn->bm", w, v.double().numpy())
    z_ref = np.zeros((2, 3, 4))
    for b in range(2):
        for m in range(3):
            for j in range(4):
                z_ref[b, m, j] = sum(w[b, m, i] * float(z[b, i, j]) for i in range(5))
    np.testing.assert_allclose(rbf_q(c, v, a, 2.0).numpy(), q_ref, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(rbf_q(c, z, a, 2.0).numpy(), z_ref, rtol=1e-4, atol=1e-5)


def test_q_at_centroids_and_greedy_action_against_loops():
    c, v = torch.randn(4, 6, 2), torch.randn(4, 6)
    w = brute_weights(c, c, 1.3)
    q_ref = np.einsum("bmn,bn->bm", w, v.double().numpy())
    np.testing.assert_allclose(q_at_centroids(c, v, 1.3).numpy(), q_ref, rtol=1e-4, atol=1e-5)
    action, q, index = greedy_action(c, v, 1.3)
    np.testing.assert_array_equal(index.numpy(), q_ref.argmax(1))
    for b in range(4):
        np.testing.assert_allclose(action[b].numpy(), c[b, q_ref[b].argmax()].numpy())
        assert abs(float(q[b]) - q_ref[b].max()) < 1e-5


def test_greedy_gap_to_dense_grid_shrinks_with_beta():
    """Eq. 2: max_a Q(s, a) - max_i Q(s, a_i) is O(e^-beta) once beta exceeds 1 / spacing."""
    gen = torch.Generator().manual_seed(3)
    batch = 100
    c = torch.linspace(-2, 2, 9, dtype=torch.float64).view(1, 9, 1).expand(batch, -1, -1)
    v = torch.randn(batch, 9, generator=gen, dtype=torch.float64)
    grid = torch.linspace(-2.5, 2.5, 5001, dtype=torch.float64).view(1, -1, 1).expand(batch, -1, -1)
    gaps = []
    for beta in (4.0, 8.0, 16.0, 32.0):
        dense_max = rbf_q(c, v, grid, beta).max(1).values
        _, best, _ = greedy_action(c, v, beta)
        gaps.append(float((dense_max - best).max()))
    assert all(g >= -1e-12 for g in gaps)  # the centroids are among the grid's competitors
    assert all(later < 0.5 * earlier for earlier, later in zip(gaps, gaps[1:])), gaps
    assert gaps[-1] < 1e-7, gaps


@pytest.mark.parametrize(
    "call",
    [
        lambda: rbf_weights(torch.randn(2, 5, 3), torch.randn(2, 4, 2), 1.0),
        lambda: rbf_weights(torch.randn(2, 5, 3), torch.randn(3, 4, 3), 1.0),
        lambda: rbf_weights(torch.randn(5, 3), torch.randn(2, 4, 3), 1.0),
        lambda: rbf_q(torch.randn(2, 5, 3), torch.randn(2, 4), torch.randn(2, 1, 3), 1.0),
        lambda: q_at_centroids(torch.randn(2, 5, 3), torch.randn(2, 5, 7), 1.0),
    ],
)
def test_shape_mismatch_raises_value_error_naming_shapes(call):
    with pytest.raises(ValueError, match=r"\[B|\[batch"):
        call()


def test_in_place_no_grad_path_equals_autograd_path():
    c, v, a = torch.randn(3, 9, 2), torch.randn(3, 9, 4), torch.randn(3, 9, 2)
    with torch.no_grad():
        fast = rbf_q(c, v, a, 1.3)
        fast_w = rbf_weights(c, a, 1.3)
    slow = rbf_q(c.requires_grad_(), v, a, 1.3)
    slow_w = rbf_weights(c, a, 1.3)
    assert slow.requires_grad and not fast.requires_grad
    torch.testing.assert_close(fast, slow.detach(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(fast_w, slow_w.detach(), rtol=1e-5, atol=1e-6)


def test_blocked_no_grad_kernel_equals_one_block(monkeypatch):
    import rbf_tutorial.rbf as rbf

    c, v, a = torch.randn(37, 40, 3), torch.randn(37, 40, 5), torch.randn(37, 40, 3)
    with torch.no_grad():
        whole = rbf.rbf_q(c, v, a, 0.7)
        monkeypatch.setattr(rbf, "NO_GRAD_BLOCK_ELEMENTS", 40 * 40 * 4)  # blocks of 4 states, a ragged tail
        blocked = rbf.rbf_q(c, v, a, 0.7)
    torch.testing.assert_close(blocked, whole)
    torch.testing.assert_close(whole, rbf_q(c.requires_grad_(), v, a, 0.7).detach(), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("beta, scale", [(1.3, 1.0), (50.0, 3.0), (2000.0, 10.0)])
def test_q_at_centroids_skips_the_max_pass_safely(beta, scale):
    """Without autograd, Q at the centroids skips softmax's max subtraction (each row's own centroid
    sits at distance ~0, so no logit exceeds ~0 and no row sums to 0): still eq. 1 in float64, even
    where every other centroid's weight underflows, and equal to the general path."""
    c, v = torch.randn(4, 6, 3) * scale, torch.randn(4, 6)
    q_ref = np.einsum("bmn,bn->bm", brute_weights(c, c, beta), v.double().numpy())
    with torch.no_grad():
        fast = q_at_centroids(c, v, beta)
        general = rbf_q(c, v, c.clone(), beta)
    assert torch.isfinite(fast).all()
    np.testing.assert_allclose(fast.numpy(), q_ref, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(fast, general, rtol=1e-5, atol=1e-6)
