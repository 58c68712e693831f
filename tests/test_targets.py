import math

import numpy as np
import pytest
import torch

from rbf_tutorial.config import Config
from rbf_tutorial.networks import RBFQNetwork
from rbf_tutorial.rbf import DISTANCE_EPS
from rbf_tutorial.targets import bootstrap_target


def kernel_row(centroids, action, beta):
    logits = [
        -beta * math.sqrt(sum((a - c) ** 2 for a, c in zip(action, ci)) + DISTANCE_EPS) for ci in centroids
    ]
    top = max(logits)
    e = [math.exp(x - top) for x in logits]
    return [x / sum(e) for x in e]


def brute_target(online, target, next_obs, rewards, discounts, double):
    """Algorithm 1 / eq. 5 one sample at a time, float64 loops: every centroid's Q, then argmax."""
    with torch.no_grad():
        outputs = {}
        for name, net in (("online", online), ("target", target)):
            values = net.values(next_obs).double().numpy()
            outputs[name] = (net.locations(next_obs).double().numpy(), values)
    out = []
    for b in range(len(rewards)):
        chooser = outputs["online" if double else "target"]
        c, v = chooser[0][b], chooser[1][b]
        mean_v = v.mean(-1) if v.ndim == 2 else v
        q = [sum(w * x for w, x in zip(kernel_row(c, c[m], online.beta), mean_v)) for m in range(len(c))]
        a_star = c[int(np.argmax(q))]
        tc, tv = outputs["target"][0][b], outputs["target"][1][b]
        w = kernel_row(tc, a_star, target.beta)
        next_value = sum(wi * vi for wi, vi in zip(w, tv))
        out.append(float(rewards[b]) + float(discounts[b]) * next_value)
    return np.array(out)


@pytest.mark.parametrize("distributional", [False, True])
@pytest.mark.parametrize("double", [False, True])
def test_bootstrap_target_matches_per_sample_loops(distributional, double):
    config = Config(
        n_centroids=6,
        value_hidden=(16,),
        location_hidden=(16,),
        beta=1.5,
        distributional=distributional,
        n_quantiles=5,
    )
    online = RBFQNetwork(3, np.array([-1.0, 0.0]), np.array([2.0, 1.0]), config).eval()
    target = RBFQNetwork(3, np.array([-1.0, 0.0]), np.array([2.0, 1.0]), config).eval()
    next_obs = torch.randn(8, 3)
    rewards = torch.randn(8)
    gamma, steps = 0.9, torch.tensor([1, 1, 2, 3, 1, 2, 1, 3])
    terminated = torch.tensor([0, 1, 0, 0, 1, 0, 0, 1], dtype=torch.float32)
    discounts = gamma ** steps.float() * (1 - terminated)
    ours = bootstrap_target(online, target, next_obs, rewards, discounts, double)
    ref = brute_target(online, target, next_obs, rewards, discounts, double)
    assert ours.shape == ((8, 5) if distributional else (8,))
    np.testing.assert_allclose(ours.numpy(), ref, rtol=1e-4, atol=1e-5)
    # terminal rows are the reward alone
    done = terminated.bool()
    expected = rewards[done].unsqueeze(1).expand(-1, 5) if distributional else rewards[done]
    torch.testing.assert_close(ours[done], expected)


def test_double_and_plain_differ_when_networks_differ():
    config = Config(n_centroids=8, value_hidden=(16,), location_hidden=(16,), beta=1.0)
    online = RBFQNetwork(2, np.array([-1.0]), np.array([1.0]), config).eval()
    target = RBFQNetwork(2, np.array([-1.0]), np.array([1.0]), config).eval()
    obs, r, d = torch.randn(64, 2), torch.zeros(64), torch.ones(64)
    plain = bootstrap_target(online, target, obs, r, d, double=False)
    double = bootstrap_target(online, target, obs, r, d, double=True)
    assert (double <= plain + 1e-6).all()  # the target's own argmax is the max of its centroid Qs
    assert (double < plain - 1e-6).any()


def test_bad_shapes_raise():
    config = Config(n_centroids=4, value_hidden=(8,), location_hidden=(8,))
    net = RBFQNetwork(2, np.array([-1.0]), np.array([1.0]), config)
    with pytest.raises(ValueError, match=r"rewards \[B\]"):
        bootstrap_target(net, net, torch.randn(4, 2), torch.randn(4, 1), torch.randn(4, 1), True)
