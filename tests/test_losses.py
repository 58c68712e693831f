import numpy as np
import pytest
import torch

from rbf_tutorial.losses import quantile_huber_loss, quantile_midpoints, td_loss


def brute_quantile_loss(pred, target, kappa, weights=None, reduction="sum"):
    B, Q = pred.shape
    out = np.zeros(B)
    for b in range(B):
        total = 0.0
        for i in range(Q):
            tau = (2 * (i + 1) - 1) / (2 * Q)
            inner = 0.0
            for j in range(target.shape[1]):
                u = float(target[b, j]) - float(pred[b, i])
                huber = 0.5 * u * u if abs(u) <= kappa else kappa * (abs(u) - 0.5 * kappa)
                inner += abs(tau - (1.0 if u < 0 else 0.0)) * huber / kappa
            total += inner / target.shape[1]
        out[b] = total if reduction == "sum" else total / Q
        if weights is not None:
            out[b] *= float(weights[b])
    return out


@pytest.mark.parametrize("kappa", [1.0, 2.5])
@pytest.mark.parametrize("reduction", ["sum", "mean"])
@pytest.mark.parametrize("weighted", [False, True])
def test_quantile_huber_matches_double_loop(kappa, reduction, weighted):
    pred, target = torch.randn(4, 6) * 2, torch.randn(4, 9) * 2
    weights = torch.rand(4) if weighted else None
    ours = quantile_huber_loss(pred, target, kappa=kappa, weights=weights, reduction=reduction)
    ref = brute_quantile_loss(pred, target, kappa, weights, reduction)
    np.testing.assert_allclose(ours.numpy(), ref, rtol=1e-5, atol=1e-6)


def test_quantile_loss_gradient_moves_quantiles_toward_targets():
    target = torch.randn(1, 1000) * 3 + 1
    pred = torch.zeros(1, 5, requires_grad=True)
    opt = torch.optim.Adam([pred], lr=0.05)
    for _ in range(1500):
        opt.zero_grad()
        # a small kappa makes quantile Huber close to pure quantile regression
        quantile_huber_loss(pred, target, kappa=0.01).sum().backward()
        opt.step()
    tau = quantile_midpoints(5).numpy()
    expected = np.quantile(target.numpy()[0], tau)
    np.testing.assert_allclose(pred.detach().numpy()[0], expected, atol=0.15)


def test_midpoints():
    np.testing.assert_allclose(quantile_midpoints(4).numpy(), [0.125, 0.375, 0.625, 0.875])


def test_td_loss_against_formula():
    pred, target, w = torch.randn(8) * 3, torch.randn(8) * 3, torch.rand(8)
    u = (target - pred).double().numpy()
    np.testing.assert_allclose(td_loss(pred, target, "mse").numpy(), u**2, rtol=1e-5)
    huber = np.where(np.abs(u) <= 1, 0.5 * u**2, np.abs(u) - 0.5)
    np.testing.assert_allclose(td_loss(pred, target, "huber").numpy(), huber, rtol=1e-5)
    np.testing.assert_allclose(td_loss(pred, target, "huber", w).numpy(), huber * w.numpy(), rtol=1e-5)


@pytest.mark.parametrize(
    "call",
    [
        lambda: quantile_huber_loss(torch.randn(4, 6), torch.randn(3, 6)),
        lambda: quantile_huber_loss(torch.randn(4), torch.randn(4, 6)),
        lambda: quantile_huber_loss(torch.randn(4, 6), torch.randn(4, 6), weights=torch.rand(3)),
        lambda: td_loss(torch.randn(4), torch.randn(5)),
        lambda: td_loss(torch.randn(4, 1), torch.randn(4, 1)),
    ],
)
def test_shape_mismatch_raises_value_error_naming_shapes(call):
    with pytest.raises(ValueError, match=r"\[B"):
        call()


def test_unknown_kind_is_named():
    with pytest.raises(ValueError, match="'mse' or 'huber'"):
        td_loss(torch.randn(3), torch.randn(3), kind="l1")
