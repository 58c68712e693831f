"""The step-based training loop of SPEC §3, and the self-contained run directory it writes.

A run directory holds: config.json, evaluations.csv (step, mean greedy return, ...), episodes.csv
(training episodes with loss, epsilon and speed), checkpoints/last.pt (+ last.buffer.npz, written
at episode ends so that --resume continues exactly), checkpoints/final.pt, and TensorBoard events
when tensorboard is installed. CSVs are rewritten atomically, so a killed run leaves them whole.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

EVAL_FIELDS = [
    "step",
    "wall_seconds",
    "train_seconds",
    "mean_return",
    "std_return",
    "min_return",
    "max_return",
    "episodes",
]
EPISODE_FIELDS = [
    "step",
    "episode",
    "return",
    "length",
    "epsilon",
    "loss",
    "steps_per_second",
    "wall_seconds",
]


def write_csv(path: Path, fields: list[str], rows: list[dict]) -> None:
    """Write rows atomically: a temporary file, then a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def read_csv(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


class RunDirectory:
    """Paths and logs of one run; resumable."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        self.checkpoints = self.root / "checkpoints"
        self.last = self.checkpoints / "last.pt"
        self.final = self.checkpoints / "final.pt"
        self.evaluations_csv = self.root / "evaluations.csv"
        self.episodes_csv = self.root / "episodes.csv"
        self.evaluations: list[dict] = []
        self.episodes: list[dict] = []

    def start(self, config_json: str, resume: bool) -> None:
        if not resume and self.last.exists():
            raise ValueError(
                f"{self.root} already holds a run (checkpoints/last.pt); resume it with "
                "--resume (resume=True) or choose another --out directory"
            )
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        (self.root / "config.json").write_text(config_json)

    def load_logs(self, up_to_step: int) -> None:
        """Keep the rows logged up to the checkpoint's step; the resumed run redoes the rest."""
        self.evaluations = [r for r in read_csv(self.evaluations_csv) if r["step"] <= up_to_step]
        self.episodes = [r for r in read_csv(self.episodes_csv) if r["step"] <= up_to_step]

    def flush(self) -> None:
        write_csv(self.evaluations_csv, EVAL_FIELDS, self.evaluations)
        write_csv(self.episodes_csv, EPISODE_FIELDS, self.episodes)


def _tensorboard(root: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # tensorboard is optional
        return None
    return SummaryWriter(str(root / "tensorboard"))


def train(
    agent,
    total_steps: int,
    callback: Callable | None = None,
    run_dir=None,
    progress_bar: bool = True,
    resume: bool = False,
) -> None:
    """Run SPEC §3's loop on agent.env until agent.num_timesteps == total_steps."""
    from tqdm.auto import tqdm

    from .agent import TrainingDiverged

    if not isinstance(total_steps, int) or total_steps <= 0:
        raise ValueError(f"total_steps must be a positive integer, got {total_steps!r}")
    config, env = agent.config, agent.env
    run = RunDirectory(run_dir) if run_dir is not None else None
    if run is not None:
        if resume and run.last.exists():
            state = agent.read_checkpoint(run.last)
            agent.load_state_dict(state, run.last.with_suffix(".buffer.npz"))
            run.load_logs(agent.num_timesteps)
        run.start(config.to_json(), resume)
        if agent.num_timesteps == 0:
            (run.root / "run.json").write_text(
                json.dumps(
                    {
                        "env_id": agent.env_id,
                        "seed": agent.seed,
                        "device": str(agent.device),
                        "total_steps": total_steps,
                    },
                    indent=2,
                )
            )
    writer = _tensorboard(run.root) if run is not None else None
    learning_starts = max(config.batch_size, config.learning_starts)

    def new_episode():
        agent.nstep.reset()
        return env.reset(seed=int(agent.rng.integers(2**31 - 1)))[0]

    def check_finite(loss_sum: torch.Tensor) -> None:
        if not torch.isfinite(loss_sum):
            if run is not None:
                run.flush()
            where = (
                f"; the last good checkpoint is {run.last}" if run is not None and run.last.exists() else ""
            )
            raise TrainingDiverged(
                f"the loss became {float(loss_sum)} by step {agent.num_timesteps}: "
                f"training stopped{where}. Try a smaller lr or reward_clip."
            ) from None

    def checkpoint() -> None:
        agent.save(run.last, include_buffer=True)
        run.flush()

    obs = None  # a new episode starts lazily, so that a checkpoint at an episode end resumes exactly
    episode_return, episode_length = 0.0, 0
    loss_sum, loss_count = torch.zeros((), device=agent.device), 0
    checkpoint_due, stop = False, False
    started = time.perf_counter() - agent.elapsed_seconds
    speed_mark = (time.perf_counter(), agent.num_timesteps)
    last_eval = run.evaluations[-1]["mean_return"] if run is not None and run.evaluations else float("nan")
    bar = tqdm(
        total=total_steps,
        initial=agent.num_timesteps,
        disable=not progress_bar,
        desc=f"{agent.env_id}",
        unit="step",
        dynamic_ncols=True,
        mininterval=0.5 if sys.stderr.isatty() else 30.0,
    )  # logs stay short off a terminal
    try:
        while agent.num_timesteps < total_steps and not stop:
            if obs is None:
                obs = new_episode()
            action = agent._explore(obs)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            agent.store(obs, action, float(reward), next_obs, bool(terminated), bool(truncated))
            agent.num_timesteps += 1
            step = agent.num_timesteps
            episode_return += float(reward)
            episode_length += 1
            obs = next_obs
            if len(agent.buffer) >= learning_starts:
                for _ in range(config.updates_per_step):
                    try:
                        loss_sum += agent.update()
                    except TrainingDiverged:  # raised early by prioritized replay's priorities
                        check_finite(torch.tensor(float("nan")))
                    loss_count += 1
            bar.update(1)

            if step % config.checkpoint_every == 0:
                checkpoint_due = True
            if step % config.eval_every == 0 or step == total_steps:
                check_finite(loss_sum)
                eval_start = time.perf_counter()
                returns = agent.evaluate(config.eval_episodes)
                agent.eval_seconds += time.perf_counter() - eval_start
                agent.elapsed_seconds = time.perf_counter() - started
                row = {
                    "step": step,
                    "wall_seconds": round(agent.elapsed_seconds, 3),
                    "train_seconds": round(agent.elapsed_seconds - agent.eval_seconds, 3),
                    "mean_return": float(returns.mean()),
                    "std_return": float(returns.std()),
                    "min_return": float(returns.min()),
                    "max_return": float(returns.max()),
                    "episodes": len(returns),
                }
                last_eval = row["mean_return"]
                if run is not None:
                    run.evaluations.append(row)
                    run.flush()
                if writer is not None:
                    writer.add_scalar("eval/mean_return", row["mean_return"], step)
                if callback is not None and callback(agent, row) is False:
                    stop = True
            if terminated or truncated:
                now = time.perf_counter()
                sps = (step - speed_mark[1]) / max(now - speed_mark[0], 1e-9)
                speed_mark = (now, step)
                check_finite(loss_sum)
                mean_loss = float(loss_sum) / loss_count if loss_count else float("nan")
                agent.num_episodes += 1
                agent.elapsed_seconds = now - started
                row = {
                    "step": step,
                    "episode": agent.num_episodes,
                    "return": episode_return,
                    "length": episode_length,
                    "epsilon": round(agent.epsilon, 5),
                    "loss": mean_loss,
                    "steps_per_second": round(sps, 2),
                    "wall_seconds": round(agent.elapsed_seconds, 3),
                }
                bar.set_postfix(
                    eval=f"{last_eval:.1f}",
                    eps=f"{agent.epsilon:.3f}",
                    loss=f"{mean_loss:.3g}",
                    sps=f"{sps:.0f}",
                    refresh=False,
                )
                if writer is not None:
                    writer.add_scalar("train/episode_return", episode_return, step)
                    if loss_count:
                        writer.add_scalar("train/loss", mean_loss, step)
                loss_sum.zero_()
                loss_count = 0
                if run is not None:
                    run.episodes.append(row)
                    if checkpoint_due and step < total_steps:
                        checkpoint()
                        checkpoint_due = False
                episode_return, episode_length = 0.0, 0
                obs = None
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    agent.elapsed_seconds = time.perf_counter() - started
    check_finite(loss_sum)
    if run is not None:
        agent.save(run.final)
        if obs is None or agent.num_timesteps >= total_steps:  # mid-episode, keep the last boundary
            checkpoint()
        else:
            run.flush()


def steps_to_threshold(evaluations: list[dict], threshold: float) -> tuple[float, float]:
    """(step, wall seconds) of the first evaluation whose mean return reaches threshold; nan if none."""
    for row in evaluations:
        if row["mean_return"] >= threshold:
            return row["step"], row["wall_seconds"]
    return math.nan, math.nan


def load_evaluations(run_dir: str | os.PathLike) -> np.ndarray:
    """evaluations.csv of a run as an array [K, 2] of (step, mean_return)."""
    rows = read_csv(Path(run_dir) / "evaluations.csv")
    return np.array([[r["step"], r["mean_return"]] for r in rows]).reshape(-1, 2)
