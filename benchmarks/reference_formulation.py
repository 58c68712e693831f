"""Benchmark (b): the distributional update as the authors' code computes it, against the library's.

    python benchmarks/reference_formulation.py [--task Pendulum-v1] [--scales cpu paper] [--repeats 5]

The reference formulation (written here only, never in the library) runs the target's value module
twice, mixes all N rows of quantiles ([B, N, N] x [B, N, Q]) before picking the argmax row, and
picks it through [B, B, ...] intermediates. Both are fed the same batch and the same weights; the
script checks that the losses and every gradient agree within float tolerance, then times a full
forward + backward of each. Writes data/benchmarks/reference_formulation.csv.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch
from common import fill

from rbf_tutorial import RBFDQN, preset
from rbf_tutorial.losses import quantile_huber_loss
from rbf_tutorial.rbf import rbf_weights
from rbf_tutorial.run_dir import write_csv
from rbf_tutorial.targets import bootstrap_target


def library_loss(agent: RBFDQN, obs, actions, rewards, next_obs, discounts) -> torch.Tensor:
    target = bootstrap_target(agent.online, agent.target, next_obs, rewards, discounts, double=False)
    pred = agent.online.q(obs, actions.unsqueeze(1)).squeeze(1)
    return quantile_huber_loss(pred, target, agent.config.kappa).mean()


def reference_loss(agent: RBFDQN, obs, actions, rewards, next_obs, discounts) -> torch.Tensor:
    net, target_net, beta = agent.online, agent.target, agent.config.beta
    B = obs.shape[0]
    with torch.no_grad():
        centroids = target_net.locations(next_obs)  # [B, N, A]
        values = target_net.values(next_obs)  # [B, N, Q]  (first run of the value module)
        all_rows = torch.bmm(rbf_weights(centroids, centroids, beta), values)  # [B, N, Q]: every row mixed
        best = all_rows.mean(-1).argmax(1)  # [B]
        picked = centroids[:, best, :]  # [B, B, A]: every state's centroids at every state's argmax
        best_action = picked.diagonal(dim1=0, dim2=1).transpose(0, 1)  # [B, A]
        values_again = target_net.values(next_obs)  # second run of the value module
        weights = rbf_weights(centroids, best_action.unsqueeze(1), beta)  # [B, 1, N]
        next_quantiles = torch.bmm(weights, values_again).squeeze(1)  # [B, Q]
        target = rewards.unsqueeze(1) + discounts.unsqueeze(1) * next_quantiles
    pred = net.q(obs, actions.unsqueeze(1)).squeeze(1)
    assert B == pred.shape[0]
    return quantile_huber_loss(pred, target, agent.config.kappa).mean()


def forward_backward(agent: RBFDQN, loss_fn, inputs) -> tuple[float, list[torch.Tensor]]:
    agent.online.zero_grad(set_to_none=True)
    loss = loss_fn(agent, *inputs)
    loss.backward()
    return float(loss), [p.grad.detach().clone() for p in agent.online.parameters()]


def timed(agent: RBFDQN, loss_fn, inputs, repeats: int) -> float:
    forward_backward(agent, loss_fn, inputs)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        forward_backward(agent, loss_fn, inputs)
        if agent.device.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--tasks", nargs="+", default=["Pendulum-v1", "HalfCheetah-v5"])
    parser.add_argument("--scales", nargs="+", default=["cpu", "paper"])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--out", default="data/benchmarks/reference_formulation.csv")
    args = parser.parse_args()
    rows = []
    print(f"{'task':<16}{'scale':<7}{'library ms':>11}{'reference ms':>13}{'speed-up':>9}  outputs")
    for task in args.tasks:
        for scale in args.scales:
            agent = RBFDQN(preset(task, "distributional", scale), seed=0, device=args.device)
            fill(agent, 2 * agent.config.batch_size)
            agent.online.eval()  # no dropout: both formulations see identical networks
            agent.target.eval()
            inputs = agent.batch_tensors(agent.buffer.sample(agent.config.batch_size))
            lib_loss, lib_grads = forward_backward(agent, library_loss, inputs)
            ref_loss, ref_grads = forward_backward(agent, reference_loss, inputs)
            max_grad_diff = max(float((a - b).abs().max()) for a, b in zip(lib_grads, ref_grads))
            equal = abs(lib_loss - ref_loss) <= 1e-5 * max(1.0, abs(ref_loss)) and all(
                torch.allclose(a, b, rtol=1e-4, atol=1e-6) for a, b in zip(lib_grads, ref_grads)
            )
            lib_s = timed(agent, library_loss, inputs, args.repeats)
            ref_s = timed(agent, reference_loss, inputs, args.repeats)
            row = {
                "task": task,
                "scale": scale,
                "device": str(agent.device),
                "threads": torch.get_num_threads(),
                "library_ms": round(1e3 * lib_s, 2),
                "reference_ms": round(1e3 * ref_s, 2),
                "speedup": round(ref_s / lib_s, 3),
                "library_loss": lib_loss,
                "reference_loss": ref_loss,
                "max_abs_grad_diff": max_grad_diff,
                "outputs_equal": equal,
            }
            rows.append(row)
            print(
                f"{task:<16}{scale:<7}{row['library_ms']:>11.1f}{row['reference_ms']:>13.1f}"
                f"{row['speedup']:>9.2f}  {'equal' if equal else 'DIFFER'} (loss {lib_loss:.6g} vs "
                f"{ref_loss:.6g}, max grad diff {max_grad_diff:.1e})",
                flush=True,
            )
            agent.env.close()
    write_csv(Path(args.out), list(rows[0]), rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
