"""The training loop of RBF-DQN (DESIGN.md §4), with its bookkeeping kept apart.

`train(agent, total_timesteps)` is the step-based loop: act, step the environment, observe, then
the gradient updates the schedule asks for once a batch is stored (`updates_per_step` after every
step, or `updates_per_episode` after each episode: `Config.update_schedule`); a greedy evaluation
every `eval_every` steps. The lines between `# ALGO LOGIC` and `# END ALGO LOGIC` are RBF-DQN; the rest
(`_Bookkeeping`: the clock, CSV logs, TensorBoard, the progress bar, checkpoints, NaN checks) only
records what happens, and can be read later or not at all.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch

from .agent import Agent
from .checkpoint import buffer_path, read_checkpoint
from .config import Config
from .errors import CheckpointError, ConfigError, TrainingDiverged
from .networks import cpu_bf16_units
from .run_dir import RunDirectory, cpu_model


@dataclass
class Clock:
    """Wall-clock of a run, carried across resumes in its checkpoints."""

    elapsed_seconds: float = 0.0
    """Training time, periodic evaluations included."""
    eval_seconds: float = 0.0
    """The part of elapsed_seconds spent in periodic evaluations."""

    @property
    def train_seconds(self) -> float:
        return self.elapsed_seconds - self.eval_seconds


def train(
    agent: Agent,
    total_timesteps: int,
    callback: Callable | None = None,
    run_dir: str | os.PathLike | RunDirectory | None = None,
    progress_bar: bool = True,
    resume: bool = False,
    resume_buffer: bool = True,
    pause_at: int | None = None,
) -> Clock:
    """Train `agent` on agent.env until agent.num_timesteps reaches total_timesteps.

    callback(agent, row): called after every evaluation with its evaluations.csv row; returning
    False stops training.
    run_dir: where the config, logs and checkpoints go (None: nothing is written).
    resume: continue the run in run_dir from checkpoints/last.pt (with its replay buffer unless
    resume_buffer=False); with no checkpoint there yet, the run starts from scratch.
    pause_at: stop early, at the first episode start at or after this step, with a checkpoint
    there, so that resuming the run later continues it exactly as if it had not stopped (a sweep's
    successive halving pauses its trials at each rung this way). Schedules still run over
    total_timesteps.
    Returns the run's Clock.
    """
    if not isinstance(total_timesteps, int) or isinstance(total_timesteps, bool) or total_timesteps <= 0:
        raise ConfigError(f"total_timesteps must be a positive integer, got {total_timesteps!r}")
    if pause_at is not None and (
        not isinstance(pause_at, int) or isinstance(pause_at, bool) or pause_at <= 0
    ):
        raise ConfigError(f"pause_at must be a positive integer or None, got {pause_at!r}")
    config, env = agent.config, agent.env
    run = run_dir if isinstance(run_dir, RunDirectory) or run_dir is None else RunDirectory(run_dir)
    clock = Clock()
    if run is not None:
        if resume and run.last.exists():
            clock = _restore(agent, run, resume_buffer)
        info = {"env_id": agent.env_id, "seed": agent.seed, "device": str(agent.device)}
        # what 'auto' became here, and on which CPU: the same config runs bf16 or float32 products by CPU
        info |= {"matmul_precision": agent.online.precision, "cpu": cpu_model(), "torch": torch.__version__}
        info["cpu_bf16_units"] = cpu_bf16_units()  # which units, if any, beside the CPU's name
        run.start(config, info | {"total_steps": total_timesteps}, resume)
    books = _Bookkeeping(agent, run, clock, total_timesteps, progress_bar)

    obs = None  # episodes start lazily, so that a checkpoint at an episode end resumes exactly
    stop = False
    try:
        while agent.num_timesteps < total_timesteps and not stop:
            if obs is None and pause_at is not None and agent.num_timesteps >= pause_at:
                break  # paused between episodes: finish() checkpoints here
            # ALGO LOGIC: one environment step, then the gradient updates
            if obs is None:
                obs, _ = env.reset(seed=agent.begin_episode())
            action = agent.act(obs)  # epsilon-greedy, Gaussian or greedy; noisy weights if config.noisy
            next_obs, reward, terminated, truncated, _ = env.step(action)
            agent.observe(obs, action, reward, next_obs, terminated, truncated)
            obs = next_obs
            for _ in range(agent.updates_due(terminated or truncated)):  # per step, or per episode
                books.add_loss(agent.update())  # sample, target, loss, Adam step, Polyak
            # END ALGO LOGIC
            books.step(float(reward))
            step = agent.num_timesteps
            if step % config.eval_every == 0 or step == total_timesteps:
                row = books.evaluate()
                if callback is not None:  # its time counts with the evaluations', not training's
                    started = time.perf_counter()
                    stop = callback(agent, row) is False
                    books.clock.eval_seconds += time.perf_counter() - started
            if terminated or truncated:
                books.end_episode()
                obs = None
        books.check_finite()
    except TrainingDiverged as error:
        raise books.diverged(error) from None
    finally:
        books.close()
    books.finish(
        mid_episode=obs is not None, paused=pause_at is not None and agent.num_timesteps < total_timesteps
    )
    return clock


def _restore(agent: Agent, run: RunDirectory, resume_buffer: bool) -> Clock:
    """Load the run's last checkpoint (and replay buffer) into agent; the logs up to its step."""
    state = read_checkpoint(run.last)
    if state.get("policy_only"):
        raise CheckpointError(
            f"{run.last} is a policy-only checkpoint (save(policy_only=True): no optimiser or target "
            "network), which plays but does not resume a run; put the run's own last.pt back, or load it "
            "with RBFDQN.load and train on from it in a new run directory"
        )
    _check_same_config(agent, state, run)
    agent.load_state_dict(state)
    if resume_buffer:
        agent.load_buffer(buffer_path(run.last))
    run.load_logs(agent.num_timesteps)
    saved = (state.get("extra") or {}).get("clock")
    if saved is None:  # checkpoints written before the clock moved here kept it in the counters
        counters = state["counters"]
        saved = {k: counters.get(k, 0.0) for k in ("elapsed_seconds", "eval_seconds")}
    return Clock(**{k: float(v) for k, v in saved.items()})


def _check_same_config(agent: Agent, state: dict, run: RunDirectory) -> None:
    """A run resumes with the config it was started with: its notes (`extra`) aside, and its total
    steps, which a resumed run may extend (`train --resume --steps N`)."""
    saved = Config.from_dict(dict(state["config"])).to_dict()
    now = agent.config.to_dict()
    differ = sorted(k for k in now if k not in ("extra", "total_steps") and saved.get(k) != now[k])
    if differ:
        changes = ", ".join(f"{k}: {saved.get(k)!r} -> {now[k]!r}" for k in differ)
        raise CheckpointError(
            f"{run.last} was made with another config ({changes}); resume with the run's own config "
            "or start a new run directory"
        )


class _Bookkeeping:
    """Everything train() records: the clock, evaluations and episodes (CSV and TensorBoard), the
    progress bar, checkpoints at episode ends, and the checks that the loss stayed finite."""

    def __init__(self, agent: Agent, run: RunDirectory | None, clock: Clock, total: int, progress_bar: bool):
        from tqdm.auto import tqdm

        self.agent, self.run, self.clock, self.total = agent, run, clock, total
        self.writer = _tensorboard(run, agent.num_timesteps) if run is not None else None
        self.started = time.perf_counter() - clock.elapsed_seconds
        self.speed_mark = (time.perf_counter(), agent.num_timesteps)
        self.loss_sum, self.loss_count = torch.zeros((), device=agent.device), 0
        self.episode_return, self.episode_length = 0.0, 0
        self.checkpoint_due = False
        self.last_eval = run.evaluations[-1]["mean_return"] if run is not None and run.evaluations else None
        self.bar = tqdm(
            total=total,
            initial=agent.num_timesteps,
            disable=not progress_bar,
            desc=agent.env_id,
            unit="step",
            dynamic_ncols=True,
            mininterval=0.5 if sys.stderr.isatty() else 30.0,  # logs stay short off a terminal
        )

    def add_loss(self, loss: torch.Tensor) -> None:
        self.loss_sum += loss  # on the device: no host sync per update
        self.loss_count += 1

    def step(self, reward: float) -> None:
        self.episode_return += reward
        self.episode_length += 1
        self.bar.update(1)
        if self.agent.num_timesteps % self.agent.config.checkpoint_every == 0:
            self.checkpoint_due = True  # written at the next episode end, where resume is exact

    def _tick(self) -> float:
        now = time.perf_counter()
        self.clock.elapsed_seconds = now - self.started
        return now

    def evaluate(self) -> dict:
        """A greedy evaluation of config.eval_episodes episodes, logged; returns its row."""
        agent = self.agent
        self.check_finite()
        eval_start = time.perf_counter()
        returns = agent.evaluate(agent.config.eval_episodes)
        self.clock.eval_seconds += time.perf_counter() - eval_start
        self._tick()
        row = {
            "step": agent.num_timesteps,
            "wall_seconds": round(self.clock.elapsed_seconds, 3),
            "train_seconds": round(self.clock.train_seconds, 3),
            "mean_return": float(returns.mean()),
            "std_return": float(returns.std()),
            "min_return": float(returns.min()),
            "max_return": float(returns.max()),
            "episodes": len(returns),
        }
        self.last_eval = row["mean_return"]
        if self.run is not None:
            self.run.evaluations.append(row)
            self.run.flush()
        if self.writer is not None:
            self.writer.add_scalar("eval/mean_return", row["mean_return"], row["step"])
        return row

    def end_episode(self) -> None:
        agent, step = self.agent, self.agent.num_timesteps
        now = self._tick()
        sps = (step - self.speed_mark[1]) / max(now - self.speed_mark[0], 1e-9)
        self.speed_mark = (now, step)
        self.check_finite()
        mean_loss = float(self.loss_sum) / self.loss_count if self.loss_count else float("nan")
        row = {
            "step": step,
            "episode": agent.num_episodes,
            "return": self.episode_return,
            "length": self.episode_length,
            "epsilon": round(agent.epsilon, 5),
            "loss": mean_loss,
            "steps_per_second": round(sps, 2),
            "wall_seconds": round(self.clock.elapsed_seconds, 3),
        }
        last_eval = "-" if self.last_eval is None else f"{self.last_eval:.1f}"
        self.bar.set_postfix(
            eval=last_eval,
            eps=f"{agent.epsilon:.3f}",
            loss=f"{mean_loss:.3g}",
            sps=f"{sps:.0f}",
            refresh=False,
        )
        if self.writer is not None:
            self.writer.add_scalar("train/episode_return", self.episode_return, step)
            if self.loss_count:
                self.writer.add_scalar("train/loss", mean_loss, step)
        self.loss_sum.zero_()
        self.loss_count = 0
        self.episode_return, self.episode_length = 0.0, 0
        if self.run is not None:
            self.run.episodes.append(row)
            if self.checkpoint_due and step < self.total:
                self.checkpoint()
                self.checkpoint_due = False

    def checkpoint(self) -> None:
        # the logs first: a kill between the two leaves rows past the old checkpoint, which a
        # resume trims, instead of a checkpoint whose rows were never written
        self.run.flush()
        self.agent.save(self.run.last, include_buffer=True, extra={"clock": dataclasses.asdict(self.clock)})

    def check_finite(self) -> None:
        if not torch.isfinite(self.loss_sum):
            raise TrainingDiverged(f"the loss became {float(self.loss_sum)}")

    def diverged(self, error: TrainingDiverged) -> TrainingDiverged:
        """The error to raise when the loss diverged: the logs are flushed, the last good checkpoint
        (if any) is named."""
        where = ""
        if self.run is not None:
            self.run.flush()
            if self.run.last.exists():
                where = f"; the last good checkpoint is {self.run.last}"
        return TrainingDiverged(
            f"{error} by step {self.agent.num_timesteps}: training stopped{where}. "
            "Try a smaller lr or reward_clip."
        )

    def close(self) -> None:
        self.bar.close()
        if self.writer is not None:
            self.writer.close()

    def finish(self, mid_episode: bool, paused: bool = False) -> None:
        """The end of train(): final.pt, and last.pt at an episode end or at the run's last step
        (there mid-episode: resuming that run to a larger total starts a fresh episode, so it is not
        the same as one longer run). paused (pause_at): last.pt only, the run is not over."""
        self._tick()
        if self.run is None:
            return
        if not paused:
            self.agent.save(self.run.final)
        if not mid_episode or self.agent.num_timesteps >= self.total:
            self.checkpoint()
        else:  # stopped by the callback mid-episode: keep the last episode-end checkpoint
            self.run.flush()


def _tensorboard(run: RunDirectory, step: int):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # tensorboard is optional
        return None
    # a resumed run drops the events a killed run logged after its checkpoint
    return SummaryWriter(str(run.tensorboard), purge_step=step if step > 0 else None)
