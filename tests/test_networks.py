import numpy as np
import pytest
import torch
import torch.nn.functional as F

from rbf_tutorial.config import Config
from rbf_tutorial.networks import (
    CentroidLocations,
    CentroidValues,
    FastDropout,
    NoisyLinear,
    RBFQNetwork,
)

LOW, HIGH = np.array([-3.0, 0.0, 10.0]), np.array([-1.0, 5.0, 10.5])


def test_locations_stay_inside_asymmetric_bounds_and_spread_over_the_box():
    module = CentroidLocations(4, LOW, HIGH, n_centroids=64, hidden=(32,), dropout=0.0)
    for scale in (0.1, 1.0, 1e4):  # huge inputs saturate tanh at the bounds, never beyond
        c = module(torch.randn(16, 4) * scale)
        assert c.shape == (16, 64, 3)
        assert (c >= torch.tensor(LOW, dtype=torch.float32)).all()
        assert (c <= torch.tensor(HIGH, dtype=torch.float32)).all()
    # the init spreads initial centroids widely: bias U(-1, 1) through tanh covers most of the box
    c = module(torch.randn(16, 4) * 0.1)
    spread = (c.amax((0, 1)) - c.amin((0, 1))).detach().numpy() / (HIGH - LOW)
    assert (spread > 0.5).all(), spread


def test_location_affine_map_hits_both_bounds():
    module = CentroidLocations(2, LOW, HIGH, n_centroids=2, hidden=(8,), dropout=0.0)
    out = module.net[-1]
    with torch.no_grad():
        out.weight.zero_()
        out.bias.copy_(torch.tensor([-50.0, -50.0, -50.0, 50.0, 50.0, 50.0]))
    c = module(torch.randn(1, 2))[0].detach().numpy()
    np.testing.assert_allclose(c[0], LOW, atol=1e-5)
    np.testing.assert_allclose(c[1], HIGH, atol=1e-5)
    with torch.no_grad():
        out.bias.zero_()
    np.testing.assert_allclose(module(torch.randn(1, 2))[0, 0].detach().numpy(), (LOW + HIGH) / 2, atol=1e-5)


def test_location_initialisation():
    module = CentroidLocations(5, LOW, HIGH, n_centroids=50, hidden=(64,))
    hidden, out = module.net[0], module.net[-1]
    assert torch.all(hidden.bias == 0)
    bound = np.sqrt(6 / (5 + 64))  # Xavier-uniform
    assert hidden.weight.abs().max() <= bound and hidden.weight.abs().max() > 0.8 * bound
    assert out.weight.abs().max() <= 0.1 and out.bias.abs().max() <= 1.0 and out.bias.abs().max() > 0.9
    assert isinstance(module.net[1], FastDropout) and module.net[1].p == 0.4


def test_fast_dropout_keeps_the_expectation_and_drops_p():
    layer = FastDropout(0.4).train()
    x = torch.ones(200, 500)
    y = layer(x)
    assert abs(float((y == 0).float().mean()) - 0.4) < 0.01
    np.testing.assert_allclose(y[y != 0].numpy(), 1 / 0.6, rtol=1e-6)
    assert abs(float(y.mean()) - 1.0) < 0.02
    torch.testing.assert_close(layer.eval()(x), x)


@pytest.mark.parametrize("bad", [(np.array([-1.0]), np.array([np.inf])), (np.array([1.0]), np.array([1.0]))])
def test_locations_reject_bad_bounds(bad):
    with pytest.raises(ValueError, match="bounds"):
        CentroidLocations(3, *bad, n_centroids=4)


def test_noisy_linear_train_differs_eval_uses_mean():
    layer = NoisyLinear(6, 4, sigma0=0.5)
    x = torch.randn(3, 6)
    layer.train()
    first = layer(x)
    np.testing.assert_array_equal(first.detach().numpy(), layer(x).detach().numpy())  # same noise
    layer.reset_noise()
    assert not torch.allclose(first, layer(x))
    layer.eval()
    expected = F.linear(x, layer.weight_mu, layer.bias_mu)
    torch.testing.assert_close(layer(x), expected)
    layer.reset_noise()
    torch.testing.assert_close(layer(x), expected)
    assert layer.epsilon_in.device == layer.weight_mu.device


def test_noisy_linear_effective_weight_formula():
    layer = NoisyLinear(3, 2, sigma0=0.5)
    np.testing.assert_allclose(layer.weight_sigma.detach().numpy(), 0.5 / np.sqrt(3))
    w, b = layer.weight_and_bias()
    expected = layer.weight_mu + layer.weight_sigma * torch.outer(layer.epsilon_out, layer.epsilon_in)
    torch.testing.assert_close(w, expected)
    torch.testing.assert_close(b, layer.bias_mu + layer.bias_sigma * layer.epsilon_out)
    # factorised noise is f(x) = sign(x) sqrt(|x|) of standard normals: |eps| has E = E|x|^0.5
    layer = NoisyLinear(4000, 1)
    assert abs(float(layer.epsilon_in.abs().pow(2).mean()) - np.sqrt(2 / np.pi)) < 0.03


def test_noisy_linear_draws_its_noise_in_its_own_dtype():
    layer = NoisyLinear(5, 3).double()
    torch.manual_seed(0)
    layer.reset_noise()
    torch.manual_seed(0)
    drawn = torch.randn(5, dtype=torch.float64)
    torch.testing.assert_close(layer.epsilon_in, drawn.sign() * drawn.abs().sqrt(), rtol=0, atol=0)
    assert layer.epsilon_out.dtype == torch.float64


def test_noisy_value_module_has_layer_norm_and_noisy_layers():
    module = CentroidValues(4, 5, hidden=(8, 8), noisy=True)
    kinds = [type(m).__name__ for m in module.trunk]
    assert kinds == ["NoisyLinear", "LayerNorm", "ReLU", "NoisyLinear", "LayerNorm", "ReLU"]
    assert isinstance(module.head, NoisyLinear)


def test_value_layer_norm_matches_a_float64_loop_and_is_off_by_default():
    plain = RBFQNetwork(3, -np.ones(2), np.ones(2), Config(value_hidden=(8, 6), n_centroids=5))
    assert not any(isinstance(m, torch.nn.LayerNorm) for m in plain.modules())
    torch.manual_seed(0)
    module = CentroidValues(4, 5, hidden=(8, 6), layer_norm=True).double()
    kinds = [type(m).__name__ for m in module.trunk]
    assert kinds == ["Linear", "LayerNorm", "ReLU", "Linear", "LayerNorm", "ReLU"]
    with torch.no_grad():  # non-trivial affine parameters, so they are checked too
        for norm in (module.trunk[1], module.trunk[4]):
            norm.weight.uniform_(0.5, 1.5)
            norm.bias.uniform_(-0.5, 0.5)
    obs = torch.randn(7, 4, dtype=torch.float64)
    expected = np.zeros((7, 5))
    for b in range(7):
        h = obs[b].tolist()
        for linear, norm in ((module.trunk[0], module.trunk[1]), (module.trunk[3], module.trunk[4])):
            w, c = linear.weight.tolist(), linear.bias.tolist()
            z = [sum(w[o][i] * h[i] for i in range(len(h))) + c[o] for o in range(len(c))]
            mean = sum(z) / len(z)
            var = sum((x - mean) ** 2 for x in z) / len(z)  # biased, as LayerNorm
            g, d = norm.weight.tolist(), norm.bias.tolist()
            h = [max(0.0, (x - mean) / np.sqrt(var + norm.eps) * g[o] + d[o]) for o, x in enumerate(z)]
        w, c = module.head.weight.tolist(), module.head.bias.tolist()
        expected[b] = [sum(w[o][i] * h[i] for i in range(len(h))) + c[o] for o in range(5)]
    np.testing.assert_allclose(module(obs).detach().numpy(), expected, rtol=1e-12, atol=1e-12)
    dueling = CentroidValues(4, 5, hidden=(8, 6), dueling=True, layer_norm=True)
    assert [type(m).__name__ for m in dueling.base_trunk] == kinds  # both streams
    noisy = CentroidValues(4, 5, hidden=(8, 6), noisy=True, layer_norm=True)
    assert [type(m).__name__ for m in noisy.trunk].count("LayerNorm") == 2  # one per layer, not two
    network = RBFQNetwork(3, -np.ones(2), np.ones(2), Config(value_hidden=(8,), value_layer_norm=True))
    assert sum(isinstance(m, torch.nn.LayerNorm) for m in network.values.modules()) == 1
    assert not any(isinstance(m, torch.nn.LayerNorm) for m in network.locations.modules())


@pytest.mark.parametrize("n_quantiles", [None, 3])
@pytest.mark.parametrize("operator", ["max", "mean"])
def test_dueling_advantage_is_zero_by_construction(n_quantiles, operator):
    module = CentroidValues(
        4, 6, hidden=(16,), n_quantiles=n_quantiles, dueling=True, dueling_operator=operator
    )
    obs = torch.randn(5, 4)
    v = module(obs)
    base = module.base_head(module.base_trunk(obs))
    advantage_part = v - (base if n_quantiles is None else base.unsqueeze(1))  # A_i - op_j A_j
    reduce = advantage_part.amax(dim=1) if operator == "max" else advantage_part.mean(dim=1)
    np.testing.assert_allclose(reduce.detach().numpy(), 0.0, atol=1e-6)
    raw = module._shape(module.head(module.trunk(obs)))
    ref = raw - (raw.amax(1, keepdim=True) if operator == "max" else raw.mean(1, keepdim=True))
    torch.testing.assert_close(advantage_part, ref)


def test_dueling_base_offset_is_base_plus_offsets():
    module = CentroidValues(4, 6, hidden=(16,), n_quantiles=3, dueling=True, dueling_operator="base_offset")
    obs = torch.randn(5, 4)
    base = module.base_head(module.base_trunk(obs)).unsqueeze(1)
    offsets = module._shape(module.head(module.trunk(obs)))
    torch.testing.assert_close(module(obs), base + offsets)


@pytest.mark.parametrize(
    "dueling,operator", [(False, "max"), (True, "max"), (True, "mean"), (True, "base_offset")]
)
@pytest.mark.parametrize("noisy", [False, True])
def test_folded_mean_head_equals_mean_of_quantiles(dueling, operator, noisy):
    module = CentroidValues(
        4, 7, hidden=(16,), n_quantiles=5, dueling=dueling, dueling_operator=operator, noisy=noisy
    )
    module.train()
    obs = torch.randn(6, 4)
    torch.testing.assert_close(module.mean_values(obs), module(obs).mean(-1), rtol=1e-5, atol=1e-5)


def test_q_network_values_at_actions_match_kernel_by_hand():
    config = Config(
        n_centroids=5, value_hidden=(16,), location_hidden=(16,), beta=2.0, distributional=True, n_quantiles=4
    )
    net = RBFQNetwork(3, np.array([-2.0]), np.array([1.0]), config).eval()
    obs, actions = torch.randn(2, 3), torch.rand(2, 4, 1) * 3 - 2
    centroids, values = net.locations(obs), net.values(obs)
    dist = (actions.unsqueeze(2) - centroids.unsqueeze(1)).pow(2).sum(-1).add(1e-7).sqrt()
    w = torch.softmax(-2.0 * dist, -1)
    torch.testing.assert_close(
        net.q(obs, actions), torch.einsum("bmn,bnq->bmq", w, values), rtol=1e-4, atol=1e-5
    )
    action, q, _ = net.greedy(obs)
    assert ((action >= -2) & (action <= 1)).all()
    at_centroids = torch.einsum(
        "bmn,bn->bm",
        torch.softmax(
            -2.0 * ((centroids.unsqueeze(2) - centroids.unsqueeze(1)).pow(2).sum(-1).add(1e-7).sqrt()), -1
        ),
        values.mean(-1),
    )
    torch.testing.assert_close(q, at_centroids.max(1).values, rtol=1e-4, atol=1e-5)


def test_parameter_groups_split_value_and_location():
    net = RBFQNetwork(3, np.array([-1.0]), np.array([1.0]), Config(value_hidden=(8,), location_hidden=(8,)))
    groups = net.parameter_groups(1e-3, 1e-4)
    assert [g["lr"] for g in groups] == [1e-3, 1e-4]
    ids = [{id(p) for p in g["params"]} for g in groups]
    assert ids[0].isdisjoint(ids[1])
    assert ids[0] | ids[1] == {id(p) for p in net.parameters()}


def test_wrong_observation_shape_raises_value_error_naming_the_shape():
    net = RBFQNetwork(
        3,
        np.array([-1.0]),
        np.array([1.0]),
        Config(value_hidden=(8,), location_hidden=(8,), distributional=True, n_quantiles=4),
    )
    for bad in (torch.randn(4, 5), torch.randn(3)):
        for call in (net.locations, net.values, net.values.mean_values, net.greedy):
            with pytest.raises(ValueError, match=r"\[B, obs_dim=3\]"):
                call(bad)
