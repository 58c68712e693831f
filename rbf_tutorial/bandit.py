"""The stochastic bandit regression of the paper's sec. 4.1 (figures 2 to 4; DESIGN.md §6).

One state (the constant 1), actions (x, y) in [-2, 2]^2, gamma = 0, and a reward drawn from three
components with probability 1/3 each: sin(x^2 + y^2), 2, and cbrt(x / 10) + 1.5 (the real cube
root). A distributional RBF-DQN head should learn all three modes; a scalar head only their mean.

    python -m rbf_tutorial.bandit --scale cpu --out data/bandit_cpu
    python -m rbf_tutorial.bandit --scale cpu --kappa 1 --out data/bandit_cpu_kappa1
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .config import Config
from .losses import quantile_huber_loss, td_loss
from .networks import RBFQNetwork

LOW, HIGH = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
PROBE_POINTS = ((-1.8, 0.0), (0.0, 0.0), (1.8, 0.0))
"""Where figure 3 shows the learned quantile histograms."""


def reward_components(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The three reward components at (x, y) -> [3, *x.shape]."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    return np.stack([np.sin(x**2 + y**2), np.full_like(x, 2.0), np.cbrt(x / 10.0) + 1.5])


def expected_reward(x, y) -> np.ndarray:
    """The exact expectation: the mean of the three components."""
    return reward_components(x, y).mean(0)


def sample_rewards(actions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One reward per action [K, 2] -> [K], each component with probability 1/3."""
    components = reward_components(actions[:, 0], actions[:, 1])
    choice = rng.integers(0, 3, size=len(actions))
    return components[choice, np.arange(len(actions))]


@dataclass
class BanditSettings:
    """Sizes and budget of one bandit regression run."""

    n_centroids: int = 200
    n_quantiles: int = 200
    value_hidden: tuple[int, ...] = (512, 512, 512)
    location_hidden: tuple[int, ...] = (512,)
    beta: float = 2.0
    lr: float = 1e-3
    lr_location: float = 1e-4
    updates: int = 50_000
    batch_size: int = 256
    n_samples: int = 100_000
    kappa: float = 0.1
    """Huber threshold of the quantile loss. The agent's 1.0 (DESIGN.md §3) is as wide as the gaps between
    these modes and smooths them together (measured: data/bandit_cpu_kappa1); 0.1 resolves them."""


BANDIT_SCALES = {
    # the authors' code's N = Q = 200 and about 50k updates
    "paper": BanditSettings(),
    # about 1/20 of the paper's FLOPs per update; a few minutes on 2 cores
    "cpu": BanditSettings(
        n_centroids=50,
        n_quantiles=50,
        value_hidden=(256, 256),
        location_hidden=(256,),
        updates=6_000,
        n_samples=50_000,
    ),
    "quick": BanditSettings(
        n_centroids=16,
        n_quantiles=24,
        value_hidden=(64, 64),
        location_hidden=(64,),
        updates=600,
        batch_size=128,
        n_samples=10_000,
    ),
}


def make_network(settings: BanditSettings, distributional: bool) -> RBFQNetwork:
    config = Config(
        task="bandit",
        n_centroids=settings.n_centroids,
        n_quantiles=settings.n_quantiles,
        value_hidden=settings.value_hidden,
        location_hidden=settings.location_hidden,
        beta=settings.beta,
        lr=settings.lr,
        lr_location=settings.lr_location,
        distributional=distributional,
        location_dropout=0.0,
    )
    return RBFQNetwork(1, LOW, HIGH, config)


def train(
    settings: BanditSettings, distributional: bool = True, seed: int = 0, log_every: int | None = None
) -> tuple[RBFQNetwork, list[tuple[int, float]]]:
    """Regress the RBF head on a fixed dataset of uniformly random actions and sampled rewards
    (gamma = 0: the target is the reward). Returns the network and (update, mean loss) pairs."""
    log_every = log_every or max(1, min(500, settings.updates // 10))
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(LOW, HIGH, size=(settings.n_samples, 2))
    rewards = torch.as_tensor(sample_rewards(actions, rng), dtype=torch.float32)
    actions_t = torch.as_tensor(actions, dtype=torch.float32)
    net = make_network(settings, distributional)
    optimizer = torch.optim.Adam(net.parameter_groups(settings.lr, settings.lr_location))
    state = torch.ones(settings.batch_size, 1)
    history, running = [], torch.zeros(())
    for update in range(1, settings.updates + 1):
        index = torch.as_tensor(rng.integers(0, settings.n_samples, settings.batch_size))
        pred = net.q(state, actions_t[index].unsqueeze(1)).squeeze(1)  # [B, Q] or [B]
        if distributional:
            loss = quantile_huber_loss(pred, rewards[index].unsqueeze(1), kappa=settings.kappa).mean()
        else:
            loss = td_loss(pred, rewards[index]).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        running += loss.detach()
        if update % log_every == 0:
            history.append((update, float(running) / log_every))
            running.zero_()
    return net.eval(), history


@torch.no_grad()
def learned_quantiles(net: RBFQNetwork, points=PROBE_POINTS) -> np.ndarray:
    """Quantiles [len(points), Q] of the distributional head at (state 1, action)."""
    actions = torch.tensor(points, dtype=torch.float32).unsqueeze(0)  # [1, P, 2]
    return net.q(torch.ones(1, 1), actions)[0].numpy()


@torch.no_grad()
def learned_mean(net: RBFQNetwork, grid: int = 41) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Learned mean Q over a grid x grid of actions -> (xs, ys, Q [grid, grid])."""
    xs = np.linspace(-2, 2, grid)
    xx, yy = np.meshgrid(xs, xs, indexing="xy")
    actions = torch.tensor(np.stack([xx.ravel(), yy.ravel()], -1), dtype=torch.float32).unsqueeze(0)
    q = net.q(torch.ones(1, 1), actions)[0]
    q = q.mean(-1) if q.ndim == 2 else q
    return xs, xs, q.numpy().reshape(grid, grid)


def run(scale: str, out: Path, seed: int = 0, kappa: float | None = None) -> dict:
    """Train the distributional and the scalar head; write quantiles, grids, figures and a summary."""
    from matplotlib.figure import Figure  # no pyplot: leaves a notebook's inline backend alone

    if scale not in BANDIT_SCALES:
        raise ValueError(f"unknown scale {scale!r}; expected one of {tuple(BANDIT_SCALES)}")
    settings = BANDIT_SCALES[scale]
    if kappa is not None:
        settings = dataclasses.replace(settings, kappa=kappa)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"scale": scale, "seed": seed, "settings": {k: v for k, v in settings.__dict__.items()}}
    exact = [float(expected_reward(x, y)) for x, y in PROBE_POINTS]
    for distributional in (True, False):
        name = "distributional" if distributional else "scalar"
        start = time.perf_counter()
        net, history = train(settings, distributional, seed)
        seconds = time.perf_counter() - start
        xs, ys, q = learned_mean(net)
        truth = expected_reward(*np.meshgrid(xs, ys, indexing="xy"))
        np.savetxt(out / f"{name}_mean_grid.csv", q, delimiter=",", fmt="%.5f")
        np.savetxt(
            out / f"{name}_loss.csv",
            np.array(history),
            delimiter=",",
            header="update,loss",
            fmt=["%d", "%.6f"],
            comments="",
        )
        entry = {
            "train_seconds": round(seconds, 1),
            "grid_mean_abs_error": float(np.abs(q - truth).mean()),
            "grid_max_abs_error": float(np.abs(q - truth).max()),
        }
        if distributional:
            quantiles = learned_quantiles(net)
            np.savetxt(
                out / "quantiles.csv",
                quantiles.T,
                delimiter=",",
                fmt="%.5f",
                header=",".join(f"q_at_{x:+.1f}_{y:+.1f}" for x, y in PROBE_POINTS),
                comments="",
            )
            entry["learned_means_at_probes"] = [float(v) for v in quantiles.mean(1)]
        else:
            actions = torch.tensor(PROBE_POINTS, dtype=torch.float32).unsqueeze(0)
            with torch.no_grad():
                entry["learned_means_at_probes"] = net.q(torch.ones(1, 1), actions)[0].tolist()
        summary[name] = entry
    summary["probe_points"] = [list(p) for p in PROBE_POINTS]
    summary["exact_means_at_probes"] = exact
    (out / "summary.json").write_text(json.dumps(summary, indent=2))

    quantiles = np.loadtxt(out / "quantiles.csv", delimiter=",", skiprows=1).T
    fig = plot_quantile_histograms(quantiles, fig=Figure(figsize=(12, 3.2)))
    fig.savefig(out / "figure3_quantile_histograms.png", dpi=110)
    return summary


def plot_quantile_histograms(quantiles: np.ndarray, title_suffix: str = "", fig=None):
    """Figure 3: histograms of learned quantiles at the probe points, with the true modes marked.
    quantiles [3, Q]; fig: a matplotlib Figure to draw on (default: a new pyplot figure)."""
    if fig is None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(12, 3.2))
    axes = fig.subplots(1, len(PROBE_POINTS), sharey=True)
    for ax, (x, y), q in zip(axes, PROBE_POINTS, quantiles):
        ax.hist(q, bins=40, range=(-0.5, 2.5), color="tab:blue", alpha=0.8)
        for mode in reward_components(x, y):
            ax.axvline(float(mode), color="tab:red", ls="--", lw=1)
        ax.set_title(f"action ({x:+.1f}, {y:+.1f}){title_suffix}")
        ax.set_xlabel("learned quantile value (reward)")
    axes[0].set_ylabel("number of quantiles")
    fig.suptitle("Learned quantiles (blue) and the three reward components (red dashes)")
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m rbf_tutorial.bandit",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--scale", default="cpu", choices=tuple(BANDIT_SCALES))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--kappa", type=float, default=None, help="Huber threshold (default 0.1)")
    parser.add_argument("--out", default="data/bandit_cpu")
    args = parser.parse_args(argv)
    summary = run(args.scale, Path(args.out), args.seed, args.kappa)
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = [
    "BANDIT_SCALES",
    "BanditSettings",
    "expected_reward",
    "learned_mean",
    "learned_quantiles",
    "plot_quantile_histograms",
    "reward_components",
    "run",
    "sample_rewards",
    "train",
]
