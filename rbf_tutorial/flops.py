"""FLOPs of one RBF-DQN update, counted from the shapes (DESIGN.md §7), and the machine's matmul rate."""

from __future__ import annotations

import time

import torch

from .config import Config
from .networks import matmul_precision


def _mlp_flops(sizes: list[int]) -> int:
    """Multiply-adds x 2 of one sample through dense layers of these widths."""
    return sum(2 * a * b for a, b in zip(sizes, sizes[1:]))


def update_flops(config: Config, obs_dim: int, action_dim: int) -> dict[str, float]:
    """FLOPs of one update of the efficient formulation, split by part. Backward counts 2x forward."""
    B, N, A = config.batch_size, config.n_centroids, action_dim
    Q = config.n_quantiles if config.distributional else 1
    streams = 2 if config.dueling else 1
    trunk = _mlp_flops([obs_dim, *config.value_hidden]) * streams
    head_full = 2 * config.value_hidden[-1] * N * Q * streams
    head_mean = 2 * config.value_hidden[-1] * N * streams
    location = _mlp_flops([obs_dim, *config.location_hidden, N * A])
    # kernel at the centroids ([B, N, N]): distances by matmul, softmax, weighted sum
    kernel_nn = B * N * N * (2 * A + 5 + 2)
    parts = {
        "online value s (fwd+bwd)": 3 * B * (trunk + head_full),
        "online location s (fwd+bwd)": 3 * B * location,
        "prediction kernel (fwd+bwd)": 3 * B * N * (2 * A + 5 + 2 * Q),
        "target value s'": B * (trunk + head_full),
        "target location s'": B * location,
        "argmax over centroids s'": kernel_nn,
        "target mixing at a*": B * N * (2 * A + 5 + 2 * Q),
        "loss": B * Q * Q * 10 if config.distributional else B * 4,
    }
    if config.double:
        parts["online value+location s' (argmax)"] = B * (trunk + head_mean + location)
    n_params = sum(
        a * b + b for a, b in zip([obs_dim, *config.value_hidden], [*config.value_hidden, N * Q])
    ) * streams + sum(
        a * b + b for a, b in zip([obs_dim, *config.location_hidden], [*config.location_hidden, N * A])
    )
    parts["Adam + Polyak"] = 14 * n_params
    parts["total"] = float(sum(parts.values()))
    return parts


def matmul_rate(
    m: int = 256, k: int = 512, n: int = 2048, repeats: int = 20, precision: str = "float32"
) -> float:
    """float32 matrix-product rate of this machine in FLOP/s (median of repeats), computed as
    `precision` says ('float32', or 'bf16' inside: Config.matmul_precision)."""
    a, b = torch.randn(m, k), torch.randn(k, n)
    times = []
    with matmul_precision(precision):
        for _ in range(3):
            a @ b
        for _ in range(repeats):
            t = time.perf_counter()
            a @ b
            times.append(time.perf_counter() - t)
    times.sort()
    return 2 * m * k * n / times[len(times) // 2]
