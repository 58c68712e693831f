"""`RBFDQN`: the agent with `learn`, the class users import.

    agent = RBFDQN(preset("Pendulum-v1", "rainbow", "cpu"), seed=0)
    agent.learn(10_000, run_dir="runs/my-run")
    action, _ = agent.predict(obs, deterministic=True)

Everything but `learn` is `agent.Agent`'s; `learn` runs `trainer.train` and, with a run directory,
`run_dir.finish_run`: the same two calls as `python -m rbf_tutorial train`, so both leave the same
run directory.
"""

from __future__ import annotations

import os
from collections.abc import Callable

from .agent import Agent
from .errors import ConfigError
from .run_dir import RunDirectory, finish_run
from .trainer import Clock, train


class RBFDQN(Agent):
    """Rainbow RBF-DQN: `RBFDQN(config, env, seed)`, then `learn`, `predict`, `evaluate`, `save`,
    `RBFDQN.load` (see agent.Agent for everything but learn)."""

    last_clock: Clock | None = None
    """The clock of the last learn() call: training seconds, evaluations included and apart."""

    def learn(
        self,
        total_timesteps: int | None = None,
        callback: Callable | None = None,
        run_dir: str | os.PathLike | None = None,
        progress_bar: bool = True,
        reset_num_timesteps: bool = True,
        resume: bool = False,
        resume_buffer: bool = True,
        final_episodes: int = 100,
        video: bool = True,
    ) -> RBFDQN:
        """Train for total_timesteps environment steps (default config.total_steps); returns self.

        reset_num_timesteps=True (the default) counts from zero: num_timesteps and num_episodes
        restart at 0, and with them the exploration schedule and PER's beta (the weights, the
        optimiser and the replay buffer are kept). False continues: the counters go on, to
        num_timesteps + total_timesteps.
        callback(agent, row): called after every evaluation with its evaluations.csv row; returning
        False stops training.
        run_dir: the run directory (config, logs, checkpoints; then the learning curve, a greedy
        evaluation of final_episodes episodes and, with video, a rollout video). None: no files.
        resume: continue the run in run_dir from its last checkpoint to its step total_timesteps
        (counted from the run's start, so the same command finishes the run); resume_buffer=False
        resumes with an empty replay buffer, for when the buffer file is lost. A finished run
        resumed to a larger total starts a fresh episode at its old end, so it differs from one
        longer run.
        """
        if total_timesteps is None:
            total_timesteps = self.config.total_steps
        if not isinstance(total_timesteps, int) or isinstance(total_timesteps, bool) or total_timesteps <= 0:
            raise ConfigError(f"total_timesteps must be a positive integer, got {total_timesteps!r}")
        if resume and run_dir is None:
            raise ConfigError("resume=True needs the run_dir of the run to continue")
        if resume and not reset_num_timesteps:
            raise ConfigError(
                "resume=True continues a run directory's own step count; reset_num_timesteps=False is for "
                "an agent in memory: use one or the other"
            )
        if resume or reset_num_timesteps:
            self.num_timesteps, self.num_episodes = 0, 0
            end = total_timesteps
        else:
            end = self.num_timesteps + total_timesteps
        run = RunDirectory(run_dir) if run_dir is not None else None
        self.last_clock = train(
            self,
            end,
            callback=callback,
            run_dir=run,
            progress_bar=progress_bar,
            resume=resume,
            resume_buffer=resume_buffer,
        )
        if run is not None:
            clock = self.last_clock
            finish_run(self, run, clock.elapsed_seconds, clock.eval_seconds, final_episodes, video)
        return self
