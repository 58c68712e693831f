"""The two modules of RBF-DQN (DESIGN.md §2, §3): centroid locations a_i(s) and centroid values v_i(s),
with the dueling and noisy options, combined into one RBF Q-network."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import Config
from .rbf import greedy_action, rbf_q


@functools.cache
def cpu_bf16_units() -> str:
    """Which units of this CPU multiply bfloat16 matrices: 'AMX and AVX-512 BF16', 'AVX-512 BF16', 'AMX'
    or 'none' (run.json records it: the bf16 kernels, and so a run's arithmetic, can differ by them)."""
    units = [
        name
        for name, present in (
            ("AMX", torch.cpu._is_amx_tile_supported()),
            ("AVX-512 BF16", torch.cpu._is_avx512_bf16_supported()),
        )
        if present
    ]
    return " and ".join(units) or "none"


def cpu_has_bf16_units() -> bool:
    """True when this CPU multiplies bfloat16 matrices in hardware (AVX-512 BF16 or AMX)."""
    return cpu_bf16_units() != "none"


def resolve_matmul_precision(precision: str) -> str:
    """Config.matmul_precision as run here: 'auto' is 'bf16' on CPUs with bf16 units, else 'float32'."""
    if precision == "auto":
        return "bf16" if cpu_has_bf16_units() else "float32"
    return precision


@contextmanager
def matmul_precision(precision: str) -> Iterator[None]:
    """Within the block, float32 matrix products on the CPU run as `precision` says ('float32', or
    'bf16': bfloat16 inside, float32 in and out). Only the two modules' MLPs use it: the RBF kernel
    computes distances as ||a||^2 + ||c||^2 - 2 a.c, whose cancellation bfloat16 cannot afford."""
    precision = resolve_matmul_precision(precision)
    if precision == "float32" or torch.compiler.is_compiling():
        # inside a compiled graph the switch cannot be traced: Agent sets it around the whole
        # compiled call instead (the kernel's distances are then computed without a product)
        yield
        return
    previous = torch.backends.mkldnn.matmul.fp32_precision
    torch.backends.mkldnn.matmul.fp32_precision = precision
    try:
        yield
    finally:
        torch.backends.mkldnn.matmul.fp32_precision = previous


class NoisyLinear(nn.Module):
    """Factorised Gaussian noisy linear layer (Fortunato et al. 2018). Eval mode uses the mean only.

    x [..., in_features] -> [..., out_features].
    """

    def __init__(self, in_features: int, out_features: int, sigma0: float = 0.5):
        super().__init__()
        self.in_features, self.out_features = in_features, out_features
        bound = 1.0 / math.sqrt(in_features)
        self.weight_mu = nn.Parameter(torch.empty(out_features, in_features).uniform_(-bound, bound))
        self.bias_mu = nn.Parameter(torch.empty(out_features).uniform_(-bound, bound))
        self.weight_sigma = nn.Parameter(torch.full((out_features, in_features), sigma0 * bound))
        self.bias_sigma = nn.Parameter(torch.full((out_features,), sigma0 * bound))
        self.register_buffer("epsilon_in", torch.zeros(in_features))
        self.register_buffer("epsilon_out", torch.zeros(out_features))
        self.reset_noise()

    @staticmethod
    def _scaled(noise: Tensor) -> Tensor:
        return noise.sign() * noise.abs().sqrt()

    @torch.no_grad()
    def reset_noise(self) -> None:
        """Draw fresh factorised noise, on the device and in the dtype of the layer."""
        for epsilon in (self.epsilon_in, self.epsilon_out):
            epsilon.copy_(self._scaled(torch.randn(len(epsilon), device=epsilon.device, dtype=epsilon.dtype)))

    def weight_and_bias(self) -> tuple[Tensor, Tensor]:
        """The effective weight [out, in] and bias [out]: noisy in train mode, the mean in eval."""
        if not self.training:
            return self.weight_mu, self.bias_mu
        weight = torch.addcmul(
            self.weight_mu, self.weight_sigma, torch.outer(self.epsilon_out, self.epsilon_in)
        )
        bias = torch.addcmul(self.bias_mu, self.bias_sigma, self.epsilon_out)
        return weight, bias

    def forward(self, x: Tensor) -> Tensor:
        return F.linear(x, *self.weight_and_bias())


class FastDropout(nn.Module):
    """Inverted dropout with the mask drawn by uniform_ and a comparison: the same distribution as
    nn.Dropout, measured 2.4x faster on CPU (bernoulli_ is slow there: 1.25 ms vs 0.51 ms for a
    [256, 256] activation)."""

    def __init__(self, p: float = 0.4):
        super().__init__()
        self.p = float(p)

    def forward(self, x: Tensor) -> Tensor:
        if not self.training or self.p == 0.0:
            return x
        keep = torch.empty_like(x).uniform_().ge_(self.p)
        return x * keep * (1.0 / (1.0 - self.p))


def _check_obs(obs: Tensor, obs_dim: int) -> None:
    if obs.ndim != 2 or obs.shape[1] != obs_dim:
        raise ValueError(f"obs must have shape [B, obs_dim={obs_dim}], got {tuple(obs.shape)}")


def _weight_and_bias(layer: nn.Module) -> tuple[Tensor, Tensor]:
    if isinstance(layer, NoisyLinear):
        return layer.weight_and_bias()
    return layer.weight, layer.bias


def _linear(in_features: int, out_features: int, noisy: bool, sigma0: float) -> nn.Module:
    return NoisyLinear(in_features, out_features, sigma0) if noisy else nn.Linear(in_features, out_features)


def mlp_trunk(
    in_dim: int,
    hidden: tuple[int, ...],
    noisy: bool = False,
    sigma0: float = 0.5,
    layer_norm: bool = False,
) -> nn.Sequential:
    """Hidden layers with ReLU; layer normalisation before each ReLU with noisy layers (appendix A.2)
    or layer_norm=True."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers.append(_linear(in_dim, width, noisy, sigma0))
        if noisy or layer_norm:
            layers.append(nn.LayerNorm(width))
        layers.append(nn.ReLU())
        in_dim = width
    return nn.Sequential(*layers)


class CentroidLocations(nn.Module):
    """a_i(s): state -> N centroids inside the action box, tanh mapped affinely onto [low, high].

    obs [B, obs_dim] -> centroids [B, N, A].
    """

    def __init__(
        self,
        obs_dim: int,
        low: np.ndarray,
        high: np.ndarray,
        n_centroids: int,
        hidden: tuple[int, ...] = (512,),
        dropout: float = 0.4,
        fast_dropout: bool = True,
        precision: str = "float32",
    ):
        super().__init__()
        self.precision = precision
        low_t = torch.as_tensor(np.asarray(low, dtype=np.float32)).flatten()
        high_t = torch.as_tensor(np.asarray(high, dtype=np.float32)).flatten()
        if low_t.shape != high_t.shape or not (torch.isfinite(low_t).all() and torch.isfinite(high_t).all()):
            raise ValueError(f"action bounds must be finite and of one shape, got low={low}, high={high}")
        if not (high_t > low_t).all():
            raise ValueError(f"action bounds need high > low on every dimension, got low={low}, high={high}")
        self.obs_dim, self.n_centroids, self.action_dim = obs_dim, n_centroids, low_t.numel()
        self.register_buffer("low", low_t)
        self.register_buffer("half_range", (high_t - low_t) / 2)
        layers: list[nn.Module] = []
        in_dim = obs_dim
        for width in hidden:
            linear = nn.Linear(in_dim, width)
            nn.init.xavier_uniform_(linear.weight)
            nn.init.zeros_(linear.bias)
            drop = FastDropout(dropout) if fast_dropout else nn.Dropout(dropout)
            layers += [linear, drop, nn.ReLU()]
            in_dim = width
        out = nn.Linear(in_dim, n_centroids * self.action_dim)
        # Small weights and a wide bias spread the initial centroids over the whole action box.
        nn.init.uniform_(out.weight, -0.1, 0.1)
        nn.init.uniform_(out.bias, -1.0, 1.0)
        layers.append(out)
        self.net = nn.Sequential(*layers)

    def forward(self, obs: Tensor) -> Tensor:
        _check_obs(obs, self.obs_dim)
        with matmul_precision(self.precision):
            out = self.net(obs)
        t = torch.tanh(out).view(obs.shape[0], self.n_centroids, self.action_dim)
        return torch.addcmul(self.low, t + 1.0, self.half_range)  # low + (t + 1) / 2 * (high - low)


class CentroidValues(nn.Module):
    """v_i(s): state -> N values, or N x Q quantiles; optionally dueling (eq. 9).

    obs [B, obs_dim] -> values [B, N] (n_quantiles=None) or [B, N, Q].
    """

    def __init__(
        self,
        obs_dim: int,
        n_centroids: int,
        hidden: tuple[int, ...] = (512, 512, 512),
        n_quantiles: int | None = None,
        dueling: bool = False,
        dueling_operator: str = "max",
        noisy: bool = False,
        sigma0: float = 0.5,
        precision: str = "float32",
        layer_norm: bool = False,
    ):
        super().__init__()
        self.precision = precision
        self.obs_dim, self.n_centroids, self.n_quantiles = obs_dim, n_centroids, n_quantiles
        self.dueling, self.dueling_operator = dueling, dueling_operator
        q = n_quantiles or 1
        self.trunk = mlp_trunk(obs_dim, hidden, noisy, sigma0, layer_norm)
        self.head = _linear(hidden[-1], n_centroids * q, noisy, sigma0)
        if dueling:  # self.trunk/self.head are the advantage stream; the base stream is separate.
            self.base_trunk = mlp_trunk(obs_dim, hidden, noisy, sigma0, layer_norm)
            self.base_head = _linear(hidden[-1], q, noisy, sigma0)

    def _shape(self, flat: Tensor) -> Tensor:
        if self.n_quantiles is None:
            return flat
        return flat.view(flat.shape[0], self.n_centroids, self.n_quantiles)

    def _combine(self, advantage: Tensor, base: Tensor) -> Tensor:
        # advantage [B, N] or [B, N, Q], base [B, 1] or [B, 1, Q] -> v like advantage
        if self.dueling_operator == "max":
            return base + advantage - advantage.max(dim=1, keepdim=True).values
        if self.dueling_operator == "mean":
            return base + advantage - advantage.mean(dim=1, keepdim=True)
        return base + advantage  # "base_offset": the reference's base support plus offsets

    def forward(self, obs: Tensor) -> Tensor:
        with matmul_precision(self.precision):
            return self._forward(obs)

    def _forward(self, obs: Tensor) -> Tensor:
        _check_obs(obs, self.obs_dim)
        out = self._shape(self.head(self.trunk(obs)))
        if not self.dueling:
            return out
        base = self.base_head(self.base_trunk(obs))  # [B, 1] or [B, Q]
        return self._combine(out, base if self.n_quantiles is None else base.unsqueeze(1))

    def mean_values(self, obs: Tensor) -> Tensor:
        """Mean over quantiles [B, N], folded into the last layer (N outputs instead of N x Q)."""
        with matmul_precision(self.precision):
            return self._mean_values(obs)

    def _mean_values(self, obs: Tensor) -> Tensor:
        if self.n_quantiles is None:
            return self._forward(obs)
        _check_obs(obs, self.obs_dim)
        if self.dueling and self.dueling_operator == "max":
            return self._forward(obs).mean(-1)  # the max is taken per quantile: not linear
        weight, bias = _weight_and_bias(self.head)
        n, q = self.n_centroids, self.n_quantiles
        out = F.linear(self.trunk(obs), weight.view(n, q, -1).mean(1), bias.view(n, q).mean(1))
        if not self.dueling:
            return out
        base_weight, base_bias = _weight_and_bias(self.base_head)
        base = F.linear(
            self.base_trunk(obs), base_weight.mean(0, keepdim=True), base_bias.mean(0, keepdim=True)
        )
        return self._combine(out, base)

    def reset_noise(self) -> None:
        for module in self.modules():
            if isinstance(module, NoisyLinear):
                module.reset_noise()


class RBFQNetwork(nn.Module):
    """The deep RBF value function: centroid locations and values combined by the kernel (eq. 1)."""

    def __init__(self, obs_dim: int, action_low: np.ndarray, action_high: np.ndarray, config: Config):
        super().__init__()
        self.beta = float(config.beta)
        self.distributional = bool(config.distributional)
        self.block_elements = config.kernel_block_elements
        self.precision = resolve_matmul_precision(config.matmul_precision)
        self.locations = CentroidLocations(
            obs_dim,
            action_low,
            action_high,
            config.n_centroids,
            config.location_hidden,
            config.location_dropout,
            config.fast_dropout,
            self.precision,
        )
        self.values = CentroidValues(
            obs_dim,
            config.n_centroids,
            config.value_hidden,
            config.n_quantiles if config.distributional else None,
            config.dueling,
            config.dueling_operator,
            config.noisy,
            config.noisy_sigma0,
            self.precision,
            config.value_layer_norm,
        )

    def q(self, obs: Tensor, actions: Tensor) -> Tensor:
        """Q at actions: obs [B, obs_dim], actions [B, M, A] -> [B, M], or quantiles [B, M, Q]."""
        return rbf_q(self.locations(obs), self.values(obs), actions, self.beta, self.block_elements)

    def greedy(self, obs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Best centroid per state: obs [B, obs_dim] -> (action [B, A], Q [B], index [B])."""
        return greedy_action(
            self.locations(obs), self.values.mean_values(obs), self.beta, self.block_elements
        )

    def reset_noise(self) -> None:
        self.values.reset_noise()

    def parameter_groups(self, lr: float, lr_location: float) -> list[dict]:
        """Adam groups: value side at lr, location side at lr_location (DESIGN.md §2)."""
        return [
            {"params": list(self.values.parameters()), "lr": lr},
            {"params": list(self.locations.parameters()), "lr": lr_location},
        ]
