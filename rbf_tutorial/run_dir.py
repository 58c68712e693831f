"""The run directory: every file a training run writes, how it is written, and how it is read back.

    config.json             the Config (variant and scale included)
    run.json                environment id, seed, device, the run's total steps, the matrix products'
                            precision, the CPU (name, family, model, bf16 units) and torch's version
    evaluations.csv         one row per periodic evaluation: step, seconds, mean/std/min/max return
    episodes.csv            one row per training episode: return, length, epsilon, loss, speed
    checkpoints/last.pt     the latest checkpoint, written at an episode end (resume continues exactly)
    checkpoints/last.buffer.npz   its replay buffer
    checkpoints/final.pt    the agent at the end of training
    learning_curve.png      evaluations.csv drawn           } written by finish_run, for the
    final_evaluation.json   a long greedy evaluation at the end } command line and the Python API
    rollout.mp4             one greedy episode rendered      } alike
    tensorboard/            TensorBoard events, when tensorboard is installed

CSV and JSON files are rewritten atomically (a temporary file, then a rename), so a killed run
leaves them whole. Seconds mean the same in every file: wall_seconds is the wall-clock of training
with its periodic evaluations, eval_seconds the part spent evaluating, train_seconds the rest.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config
from .errors import RunDirectoryError
from .plotting import save_learning_curve
from .render import can_render, render_rollout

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
"""evaluations.csv: train_seconds is wall_seconds less the time spent evaluating."""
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
"""episodes.csv: loss is the mean over the episode's updates (nan before the first update)."""
INTEGER_FIELDS = {"step", "episode", "length", "episodes"}
"""Columns of the two logs that hold integers (read_csv reads every column as a float)."""


# ---------------------------------------------------------------------- files
def cpu_model() -> str:
    """The CPU's model name with its family and model numbers (Linux: /proc/cpuinfo; a name like
    'AMD EPYC' covers several generations), else platform.processor(), else 'unknown'."""
    fields = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if not key.strip():
                    break  # the end of the first processor's block
                fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    if "model name" not in fields:
        return platform.processor() or "unknown"
    numbers = [f"{key} {fields[key]}" for key in ("cpu family", "model") if key in fields]
    return fields["model name"] + (f" ({', '.join(numbers)})" if numbers else "")


def write_csv(path: str | os.PathLike, fields: list[str], rows: list[dict]) -> Path:
    """Write rows atomically: a temporary file, then a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)
    return path


def read_csv(path: str | os.PathLike) -> list[dict]:
    """Rows of a numeric CSV as dicts of floats; [] if the file does not exist."""
    path = Path(path)
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def read_text_csv(path: str | os.PathLike) -> list[dict]:
    """Rows of a CSV as dicts of strings, as written (trials.csv, halving.csv); [] if it does not exist."""
    path = Path(path)
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def write_json(path: str | os.PathLike, data: Any) -> Path:
    """Write JSON atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


def read_json(path: str | os.PathLike) -> Any:
    """A JSON file's content, or None if the file does not exist."""
    path = Path(path)
    return json.loads(path.read_text()) if path.is_file() else None


# ---------------------------------------------------------------------- writing a run
class RunDirectory:
    """The paths of one run, and its logs in memory (rewritten to disk by flush)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        self.config_json = self.root / "config.json"
        self.run_json = self.root / "run.json"
        self.evaluations_csv = self.root / "evaluations.csv"
        self.episodes_csv = self.root / "episodes.csv"
        self.checkpoints = self.root / "checkpoints"
        self.last = self.checkpoints / "last.pt"
        self.final = self.checkpoints / "final.pt"
        self.learning_curve_png = self.root / "learning_curve.png"
        self.final_evaluation_json = self.root / "final_evaluation.json"
        self.rollout_mp4 = self.root / "rollout.mp4"
        self.tensorboard = self.root / "tensorboard"
        self.evaluations: list[dict] = []
        self.episodes: list[dict] = []

    def __repr__(self) -> str:
        return f"RunDirectory({str(self.root)!r})"

    def start(self, config: Config, info: dict, resume: bool) -> None:
        """Create the directory of a run. Starting a new run where one exists (its config.json) is
        an error unless resume (with resume and no checkpoint yet, the run starts from scratch)."""
        if not resume and (self.last.exists() or self.config_json.exists()):
            what = "checkpoints/last.pt" if self.last.exists() else "config.json, no checkpoint yet"
            raise RunDirectoryError(
                f"{self.root} already holds a run ({what}); resume it with --resume (resume=True) "
                "or choose another --out directory"
            )
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        write_json(self.config_json, config.to_dict())
        if not (resume and self.run_json.exists()):
            write_json(self.run_json, info)

    def load_logs(self, up_to_step: int) -> None:
        """Keep the rows logged up to the checkpoint's step; the resumed run redoes the rest."""

        def kept(path: Path) -> list[dict]:
            rows = [r for r in read_csv(path) if r["step"] <= up_to_step]
            return [{k: int(v) if k in INTEGER_FIELDS else v for k, v in r.items()} for r in rows]

        self.evaluations, self.episodes = kept(self.evaluations_csv), kept(self.episodes_csv)

    def flush(self) -> None:
        write_csv(self.evaluations_csv, EVAL_FIELDS, self.evaluations)
        write_csv(self.episodes_csv, EPISODE_FIELDS, self.episodes)


def finish_run(
    agent,
    run: RunDirectory,
    wall_seconds: float,
    eval_seconds: float,
    final_episodes: int = 100,
    video: bool = True,
) -> dict:
    """The files of a finished run: learning_curve.png, final_evaluation.json (a greedy evaluation of
    final_episodes episodes) and rollout.mp4 (one greedy episode; skipped with video=False or when
    the environment cannot render rgb_array frames).
    Returns the final evaluation's summary."""
    config = agent.config
    title = f"{config.variant} RBF-DQN on {agent.env_id} ({config.scale}, seed {agent.seed})"
    save_learning_curve(load_evaluations(run.root), run.learning_curve_png, title=title)
    returns = agent.evaluate(final_episodes)
    summary = {
        "task": agent.env_id,
        "variant": config.variant,
        "scale": config.scale,
        "seed": agent.seed,
        "steps": agent.num_timesteps,
        "wall_seconds": round(wall_seconds, 1),
        "eval_seconds": round(eval_seconds, 1),
        "train_seconds": round(wall_seconds - eval_seconds, 1),
        "final_episodes": len(returns),
        "final_mean_return": float(returns.mean()),
        "final_std_return": float(returns.std()),
    }
    summary["video"] = bool(video and can_render(agent.env))
    if summary["video"]:
        render_rollout(agent, run.rollout_mp4, seed=agent.seed or 0)
    write_json(run.final_evaluation_json, summary)
    return summary


# ---------------------------------------------------------------------- reading runs back
@dataclass
class Run:
    """One run directory, read back."""

    root: Path
    config: Config
    info: dict  # run.json
    evaluations: list[dict]
    episodes: list[dict]
    final: dict | None  # final_evaluation.json, None if the run did not finish

    @property
    def curve(self) -> np.ndarray:
        """[K, 2] of (step, mean greedy return)."""
        return np.array([[r["step"], r["mean_return"]] for r in self.evaluations]).reshape(-1, 2)


def read_run(root: str | os.PathLike) -> Run:
    """A run directory's config, logs and final evaluation; RunDirectoryError if it is not one."""
    run = RunDirectory(root)
    config = read_json(run.config_json)
    if config is None:
        raise RunDirectoryError(f"{run.root} is not a run directory (no config.json)")
    return Run(
        root=run.root,
        config=Config.from_dict(config),
        info=read_json(run.run_json) or {},
        evaluations=read_csv(run.evaluations_csv),
        episodes=read_csv(run.episodes_csv),
        final=read_json(run.final_evaluation_json),
    )


def load_evaluations(root: str | os.PathLike) -> np.ndarray:
    """evaluations.csv of a run as an array [K, 2] of (step, mean_return)."""
    rows = read_csv(Path(root) / "evaluations.csv")
    return np.array([[r["step"], r["mean_return"]] for r in rows]).reshape(-1, 2)


def load_curves(roots) -> list[np.ndarray]:
    """load_evaluations of each run directory: the input of plotting.plot_learning_curves."""
    return [load_evaluations(root) for root in roots]


def steps_to_threshold(
    evaluations: list[dict], threshold: float, seconds: str = "wall_seconds"
) -> tuple[float, float]:
    """(step, seconds) of the first evaluation whose mean return reaches threshold; nan if none.

    seconds: the column to report, 'wall_seconds' or 'train_seconds' (runs logged before
    evaluations were timed apart have wall seconds only, which then stand in)."""
    for row in evaluations:
        if row["mean_return"] >= threshold:
            return row["step"], row.get(seconds, row["wall_seconds"])
    return math.nan, math.nan


def summarize(folder: str | os.PathLike, threshold: float = -200.0) -> list[dict]:
    """One row per run directory under folder: final evaluation, first step (and seconds) at which
    the evaluation mean reached threshold. Writes folder/summary.csv."""
    folder = Path(folder)
    roots = sorted(p.parent for p in folder.glob("*/evaluations.csv"))
    if not roots:
        raise RunDirectoryError(f"no run directories (with evaluations.csv) under {folder}")
    rows = []
    for root in roots:
        run = read_run(root)
        final = run.final or {}
        step, seconds = steps_to_threshold(run.evaluations, threshold)
        rows.append(
            {
                "run": root.name,
                "task": run.config.task,
                "variant": run.config.variant,
                "scale": run.config.scale,
                "seed": run.info.get("seed", final.get("seed", "")),
                "steps": int(run.evaluations[-1]["step"]) if run.evaluations else 0,
                "wall_seconds": final.get("wall_seconds", final.get("train_seconds", "")),
                "train_seconds": final.get("train_seconds", ""),
                f"step_to_{threshold:g}": step,
                f"seconds_to_{threshold:g}": seconds,
                "final_episodes": final.get("final_episodes", ""),
                "final_mean_return": round(final["final_mean_return"], 1) if final else "",
                "final_std_return": round(final["final_std_return"], 1) if final else "",
            }
        )
    write_csv(folder / "summary.csv", list(rows[0]), rows)
    return rows
