"""Sweeps: a grid of tasks x variants x config overrides x seeds, run on Ray Tune, resumable.

    python -m rbf_tutorial sweep --tasks Pendulum-v1 --variants vanilla rainbow --seeds 0 1 2 3 4 \
        --out sweeps/pendulum
    python -m rbf_tutorial sweep sweeps/pendulum_cpu.toml --out sweeps/pendulum   # the grid from a file
    python -m rbf_tutorial sweep ... --resume              # after a kill: finish the grid
    python -m rbf_tutorial sweep ... --address HOST:6379   # the same grid on a Ray cluster

A grid is every task x variant x combination of `overrides` (--set KEY=V1,V2) x `points` (a list
of override sets, each one candidate: `[[points]]` tables in a sweep file) x seed. With `rungs`,
the sweep is a successive-halving search (Jamieson and Talwalkar 2016; Li et al. 2018): every
candidate trains to the first rung, the best `keep` fraction of each task and variant (scored by
the mean return of their evaluations in the second half of the steps so far, averaged over seeds)
go on to the next rung, and so on to `steps`. Trials are paused at a rung with a checkpoint
(`trainer.train(pause_at=...)`), so a promoted trial is the same run as one never paused.

Every trial is a normal training run (`RBFDQN.learn` with a run directory) under SWEEP/runs/; Ray
Tune only places trials on CPUs (one CPU and one torch thread per trial by default, so a 2-core
machine runs two side by side) and reports which ones failed. The sweep folder:

    sweep.json     the grid, the command, package versions (a resumed sweep must have the same grid,
                   but for its outputs: video, diagnostics, threshold, compare)
    trials.csv     one row per trial: its run directory, status (finished, errored, unfinished, or
                   stopped at a rung by successive halving), error
    halving.csv    with rungs: each candidate's score at each rung it reached, and where it stopped
    runs/NAME/     the run directories (run_dir.py lists their files)
    tune/          Ray Tune's own records of each invocation

Resuming skips finished trials (their run directory has final_evaluation.json) and continues the
others from their last checkpoint, so a killed sweep loses at most the steps since each trial's
last checkpoint and writes no log row twice. A lock file per trial keeps two processes from
writing one run directory.
"""

from __future__ import annotations

import dataclasses
import fcntl
import itertools
import json
import logging
import os
import platform
import re
import sys
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .config import SCALES, Config
from .diagnostics import Diagnostics
from .errors import ClusterError, ConfigError, RBFTutorialError, RunDirectoryError
from .presets import NOTED_FIELDS, preset
from .rbfdqn import RBFDQN
from .run_dir import RunDirectory, read_json, read_text_csv, write_csv, write_json
from .trainer import train
from .variants import SWITCHES

SWEEP_FORMAT = 1
TRIAL_FIELDS = [
    "name",
    "task",
    "variant",
    "scale",
    "seed",
    "overrides",
    "status",
    "stopped_at",
    "final_mean_return",
    "error",
]


@dataclass
class Sweep:
    """A grid of training runs: every task x variant x combination of overrides x seed."""

    tasks: list[str]
    variants: list[str]
    seeds: list[int]
    scale: str = "cpu"
    steps: int | None = None
    """Environment steps per run (None: each preset's total_steps)."""
    overrides: dict[str, list] = field(default_factory=dict)
    """Config field -> the values to try; the grid takes every combination."""
    final_episodes: int = 100
    """Greedy episodes of each run's final evaluation."""
    video: bool = False
    """Render a rollout video at the end of each run."""
    threshold: float | None = None
    """For the report: the return whose first crossing is timed (steps and seconds)."""
    compare: list[str] | None = None
    """For the report: two variants [A, B]; the report gives P(A > B) per task."""
    points: list[dict] = field(default_factory=list)
    """Override sets, each one candidate (crossed with `overrides`); [] is one empty set."""
    rungs: list[int] = field(default_factory=list)
    """Successive halving: the steps at which candidates are compared and the worse ones stopped
    (ascending, each below every trial's run length); [] runs every trial to the end."""
    keep: float = 1 / 3
    """The fraction of each task and variant's candidates promoted at a rung (at least one)."""
    diagnostics: bool = False
    """Measure `diagnostics.Diagnostics` after every evaluation of every trial (diagnostics.csv)."""

    def __post_init__(self) -> None:
        self.tasks, self.variants = list(self.tasks), list(self.variants)
        self.seeds = list(self.seeds)
        self.overrides = {
            k: list(v) if isinstance(v, (list, tuple)) else [v] for k, v in self.overrides.items()
        }
        self.points = [dict(p) if isinstance(p, dict) else p for p in self.points]
        if not isinstance(self.rungs, (list, tuple)):
            raise ConfigError(f"rungs must be a list of step counts, got {self.rungs!r}")
        self.rungs = list(self.rungs)
        self.validate()

    def validate(self) -> None:
        """ConfigError naming the first problem; builds every trial's Config, so that a bad variant,
        task, field or value is found before anything runs."""
        for name in ("tasks", "variants", "seeds"):
            if not getattr(self, name):
                raise ConfigError(f"the sweep's {name} list is empty: the grid would have no trials")
        if any(not isinstance(s, int) or isinstance(s, bool) for s in self.seeds):
            raise ConfigError(f"seeds must be integers, got {self.seeds}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"seeds repeat: {self.seeds}")
        if self.scale not in SCALES:
            raise ConfigError(f"unknown scale {self.scale!r}; expected one of {SCALES}")
        if self.steps is not None and (not isinstance(self.steps, int) or self.steps <= 0):
            raise ConfigError(f"steps must be a positive integer or None, got {self.steps!r}")
        if self.compare is not None and (
            len(self.compare) != 2 or not set(self.compare) <= set(self.variants)
        ):
            raise ConfigError(
                f"compare must name two of the sweep's variants {self.variants}, got {self.compare}"
            )
        if any(not isinstance(p, dict) for p in self.points):
            raise ConfigError(f"points must be a list of {{field: value}} tables, got {self.points!r}")
        for point in self.points:
            both = sorted(set(point) & set(self.overrides))
            if both:
                raise ConfigError(f"{both} set both in overrides and in the point {point}: set each in one")
        if self.rungs:
            if any(not isinstance(r, int) or isinstance(r, bool) or r <= 0 for r in self.rungs):
                raise ConfigError(f"rungs must be positive step counts, got {self.rungs}")
            if self.rungs != sorted(set(self.rungs)):
                raise ConfigError(f"rungs must ascend without repeats, got {self.rungs}")
        if not (isinstance(self.keep, (int, float)) and 0 < self.keep < 1):
            raise ConfigError(f"keep must be a fraction between 0 and 1 (exclusive), got {self.keep!r}")
        known = {f.name for f in dataclasses.fields(Config)} - {"task", "variant", "scale", "extra"}
        point_values: dict[str, list] = {}
        for point in self.points:
            for key, value in point.items():
                point_values.setdefault(key, []).append(value)
        for key, values in [*self.overrides.items(), *point_values.items()]:
            if key in SWITCHES and key != "n_step":
                raise ConfigError(
                    f"--set {key}: components are chosen by the variants (e.g. 'dist_double'), not --set"
                )
            if key not in known:
                raise ConfigError(
                    f"--set {key}: Config has no field {key!r}; fields that can be set: {sorted(known)}"
                )
            if not values:
                raise ConfigError(f"--set {key}: no values")
        names = [trial.name for trial in self.trials()]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ConfigError(f"the grid repeats trials (a value given twice?): {repeated}")
        for trial in self.trials():
            config = trial.config()
            if self.rungs and self.rungs[-1] >= config.total_steps:
                raise ConfigError(
                    f"rung {self.rungs[-1]} is not below the run length {config.total_steps} of "
                    f"{trial.name}: rungs are steps where a run can still be stopped"
                )
            off = [r for r in self.rungs if r % config.eval_every]
            if off:
                raise ConfigError(
                    f"rungs {off} are not multiples of {trial.name}'s eval_every {config.eval_every}: a "
                    "rung is scored by the evaluations up to it, so it must fall on one"
                )

    def trials(self) -> list[Trial]:
        keys = sorted(self.overrides)
        combos = [dict(zip(keys, c)) for c in itertools.product(*(self.overrides[k] for k in keys))]
        combos = [combo | point for point in (self.points or [{}]) for combo in combos]
        return [
            Trial(task, variant, self.scale, seed, combo, self.steps)
            for task, variant, combo, seed in itertools.product(self.tasks, self.variants, combos, self.seeds)
        ]

    def to_dict(self) -> dict:
        """The grid as plain JSON data (tuples become lists), as sweep.json records it."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    @classmethod
    def from_dict(cls, data: dict) -> Sweep:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown sweep keys {unknown}; accepted: {sorted(known)}")
        missing = sorted({"tasks", "variants", "seeds"} - set(data))
        if missing:
            raise ConfigError(f"the sweep needs {missing}")
        return cls(**data)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> Sweep:
        """A sweep from a TOML or JSON file: the fields of Sweep, with overrides as a [set] table."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"no sweep file at {path}")
        try:
            if path.suffix == ".toml":
                import tomllib

                data = tomllib.loads(path.read_text())
            elif path.suffix == ".json":
                data = json.loads(path.read_text())
            else:
                raise ConfigError(f"{path}: a sweep file is .toml or .json")
        except (ValueError, UnicodeDecodeError) as error:  # tomllib.TOMLDecodeError is a ValueError
            raise ConfigError(f"{path} is not valid {path.suffix[1:].upper()}: {error}") from None
        if "set" in data:
            data["overrides"] = data.pop("set")
        return cls.from_dict(data)


@dataclass
class Trial:
    """One run of a sweep."""

    task: str
    variant: str
    scale: str
    seed: int
    overrides: dict[str, Any]
    steps: int | None = None

    @property
    def candidate(self) -> str:
        """The name of its configuration: task, variant, scale and overrides (the seed apart)."""
        parts = [self.task, self.variant, self.scale]
        parts += [f"{k}={_short(v)}" for k, v in sorted(self.overrides.items())]
        return "_".join(parts)

    @property
    def name(self) -> str:
        return f"{self.candidate}_seed{self.seed}"

    def config(self) -> Config:
        config = preset(self.task, self.variant, self.scale)
        if self.steps is not None:  # the run's length is its budget: PER's beta anneals over it
            config = dataclasses.replace(config, total_steps=self.steps)
        if not self.overrides:
            return config
        changes = {k: _typed(k, v, getattr(config, k)) for k, v in self.overrides.items()}
        # a preset's note on why it chose a value no longer describes a value overridden by another
        changed = {k for k, v in changes.items() if v != getattr(config, k)}
        extra = {k: v for k, v in config.extra.items() if not NOTED_FIELDS.get(k, set()) & changed}
        return dataclasses.replace(
            config, **changes, extra=extra, scale="custom" if _changes_size(changes) else config.scale
        )


def _short(value: Any) -> str:
    text = json.dumps(value, separators=(",", ":")) if not isinstance(value, str) else value
    return re.sub(r"[^A-Za-z0-9.+\-,]", "", text)


def _changes_size(changes: dict) -> bool:
    # a scale names sizes and budgets: overriding one makes the config a custom scale
    sizes = {
        "n_centroids",
        "value_hidden",
        "location_hidden",
        "n_quantiles",
        "batch_size",
        "buffer_size",
        "total_steps",
    }
    return bool(sizes & set(changes))


def _typed(key: str, value: Any, current: Any) -> Any:
    """value as the type of the field's current value; ConfigError if it is not of that kind."""
    kind = type(current)
    if isinstance(current, bool):
        ok = isinstance(value, bool)
    elif isinstance(current, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(current, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(current, tuple):
        ok = isinstance(value, (list, tuple)) and all(isinstance(v, int) for v in value)
        value = tuple(value) if ok else value
    elif current is None:  # optional fields (grad_clip, kernel_block_elements): a number or None
        ok = value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))
    else:
        ok = isinstance(value, kind)
    if not ok:
        raise ConfigError(f"--set {key}={value!r}: expected a {kind.__name__} like the default {current!r}")
    return value


def parse_overrides(items: Sequence[str]) -> dict[str, list]:
    """['lr=1e-4,3e-4', 'double=true'] -> {'lr': [1e-4, 3e-4], 'double': [True]}. Values are JSON
    (numbers, true/false, null, [lists]) or plain strings; commas outside brackets separate values."""
    out: dict[str, list] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key or not text:
            raise ConfigError(f"--set {item!r}: expected key=value[,value...]")
        values = []
        for part in _split_top_level(text):
            try:
                values.append(json.loads(part))
            except json.JSONDecodeError:
                values.append(part)
        out.setdefault(key.strip(), []).extend(values)
    return out


def _split_top_level(text: str) -> list[str]:
    parts, depth, current = [], 0, ""
    for char in text:
        depth += char == "["
        depth -= char == "]"
        if char == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += char
    return [p.strip() for p in parts + [current] if p.strip()]


# ---------------------------------------------------------------------- running
def versions() -> dict:
    """Versions of Python and of the packages a run depends on."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in ("rbf-tutorial", "torch", "gymnasium", "mujoco", "numpy", "ray"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _run_trial(tune_config: dict) -> None:
    """A Ray Tune function trainable: one normal training run, resumed if it had started."""
    import torch
    from ray import tune

    params = tune_config["params"]
    torch.set_num_threads(params["threads"])
    trial = Trial(**params["trial"])
    run = RunDirectory(params["run_dir"])
    lock_path = Path(params["lock"])
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunDirectoryError(
                f"another process is writing {run.root} (it holds {lock_path}); stop it before resuming"
            ) from None

        def report(agent, row):
            tune.report({k: row[k] for k in ("step", "mean_return", "train_seconds")})

        callback = report
        if params.get("diagnostics"):
            callback = Diagnostics(run.root / "diagnostics.csv", then=report)

        (run.root / "error.txt").unlink(missing_ok=True)  # from an earlier attempt
        try:
            agent = RBFDQN(trial.config(), seed=trial.seed, device=params["device"])
            if params.get("pause_at") is not None:  # to a rung of successive halving, no final files
                train(
                    agent,
                    agent.config.total_steps,
                    callback=callback,
                    run_dir=run,
                    progress_bar=False,
                    resume=True,
                    pause_at=params["pause_at"],
                )
                return
            agent.learn(
                agent.config.total_steps,
                callback=callback,
                run_dir=run.root,
                progress_bar=False,
                resume=True,
                final_episodes=params["final_episodes"],
                video=params["video"],
            )
        except Exception as error:
            if not isinstance(error, RBFTutorialError):  # a bug: keep its whole traceback
                run.root.mkdir(parents=True, exist_ok=True)
                (run.root / "error.txt").write_text(traceback.format_exc())
            raise


def _init_ray(address: str | None, num_cpus: int | None) -> bool:
    """Start a small local Ray (no dashboard, a small object store, quiet logs) or connect to the
    cluster at address (or $RAY_ADDRESS). Returns whether this call started Ray."""
    address = address or os.environ.get("RAY_ADDRESS")
    if address:
        # `ray start` turns token authentication on (Ray 2.60); a driver sends its token only when
        # asked to, so ask when a token is at hand and the user chose no mode (before ray's import
        # reads the setting)
        token = os.environ.get("RAY_AUTH_TOKEN") or os.environ.get("RAY_AUTH_TOKEN_PATH")
        if "RAY_AUTH_MODE" not in os.environ and (token or Path("~/.ray/auth_token").expanduser().is_file()):
            os.environ["RAY_AUTH_MODE"] = "token"
    try:
        import ray
    except ImportError:
        raise ConfigError("sweeps run on Ray Tune: pip install 'ray[tune]==2.60.0'") from None
    if ray.is_initialized():
        return False
    quiet = dict(log_to_driver=False, logging_level=logging.ERROR, configure_logging=True)
    if address:
        try:
            ray.init(address=address, **quiet)
        except (ConnectionError, RuntimeError) as error:
            raise ClusterError(
                f"cannot connect to the Ray cluster at {address}: {str(error).splitlines()[0]}. Is it "
                "running (`ray status --address ...`)? With token authentication (the default of "
                "`ray start`) set RAY_AUTH_MODE=token and the cluster's token (~/.ray/auth_token or "
                "RAY_AUTH_TOKEN); without it, RAY_AUTH_MODE=disabled"
            ) from None
    else:
        # "local": a new Ray of our own, even where `ray start` left a cluster file behind
        ray.init(
            "local", num_cpus=num_cpus, include_dashboard=False, object_store_memory=100 * 2**20, **quiet
        )
    return True


def run_sweep(
    sweep: Sweep,
    folder: str | os.PathLike,
    resume: bool = False,
    cpus_per_trial: int = 1,
    address: str | None = None,
    num_cpus: int | None = None,
    device: str = "cpu",
    command: str | None = None,
) -> list[dict]:
    """Run (or, with resume, finish) a sweep into folder; returns the rows of trials.csv.

    cpus_per_trial: CPUs Ray reserves per trial, and the torch threads each trial uses.
    address: a Ray cluster's address (default $RAY_ADDRESS; none: a local Ray on num_cpus CPUs,
    default all). A crashed trial is reported in its row and does not stop the others.
    """
    if not isinstance(cpus_per_trial, int) or cpus_per_trial <= 0:
        raise ConfigError(f"cpus_per_trial must be a positive integer, got {cpus_per_trial!r}")
    folder = Path(folder)
    record = read_json(folder / "sweep.json")
    if record is not None and not resume:
        raise RunDirectoryError(
            f"{folder} already holds a sweep (sweep.json); finish it with --resume or use another --out"
        )
    grid = sweep.to_dict()
    if record is not None and _same_grid(record.get("grid"), grid) is False:
        saved = record.get("grid") or {}
        differ = {
            k: (saved.get(k), grid[k]) for k in grid if k not in OUTPUT_FIELDS and saved.get(k) != grid[k]
        }
        raise RunDirectoryError(
            f"{folder} holds a sweep of another grid (saved -> now: {differ or saved}); resume it with "
            "its own grid, or run this grid in another folder"
        )
    folder.mkdir(parents=True, exist_ok=True)
    invocation = {
        "command": command or "rbf_tutorial.sweep.run_sweep (Python)",
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
        "cpus_per_trial": cpus_per_trial,
        "address": address or os.environ.get("RAY_ADDRESS"),
        "versions": versions(),
    }
    invocations = [*(record or {}).get("invocations", []), invocation]
    write_json(folder / "sweep.json", {"format": SWEEP_FORMAT, "grid": grid, "invocations": invocations})

    trials = sweep.trials()
    # the table first, so that the report of a killed sweep still knows each run's overrides
    write_csv(folder / "trials.csv", TRIAL_FIELDS, [_trial_row(folder, t, None) for t in trials])
    errors: dict[str, str] = {}
    stopped: dict[str, int] = {}  # trial name -> the rung it was stopped at
    alive = trials
    for rung in [*sweep.rungs, None]:  # None: the end of the runs
        pending = [t for t in alive if not _reached(folder, t, rung)]
        for trial in pending:  # an earlier attempt's error is not this one's
            errors.pop(trial.name, None)
        if pending:
            errors |= _fit(sweep, folder, pending, cpus_per_trial, address, num_cpus, device, rung)
            # Ray Tune stops its trials gracefully on SIGINT (Ctrl+C) and returns from fit: then some
            # trial has neither got there nor failed, and no rung may be judged on its partial run
            cut_short = [t for t in pending if t.name not in errors and not _reached(folder, t, rung)]
            if cut_short:
                _write_trials(folder, trials, errors, stopped)
                raise KeyboardInterrupt(
                    f"sweep interrupted: {len(cut_short)} trials did not reach "
                    f"{'the end' if rung is None else f'the rung at {rung} steps'}"
                )
        if rung is None:
            break
        alive = _promote(sweep, folder, alive, rung, errors)
        stopped |= {t.name: rung for t in trials if t.name not in stopped and t not in alive}
        _write_trials(folder, trials, errors, stopped)
    return _write_trials(folder, trials, errors, stopped)


def _write_trials(folder: Path, trials: list[Trial], errors: dict, stopped: dict) -> list[dict]:
    rows = [_trial_row(folder, t, errors.get(t.name), stopped.get(t.name)) for t in trials]
    write_csv(folder / "trials.csv", TRIAL_FIELDS, rows)
    return rows


OUTPUT_FIELDS = ("video", "diagnostics", "threshold", "compare")
"""Sweep fields that change what is written or reported, never a trial's numbers: a resumed sweep
may change them (diagnostics.csv then starts where the run resumed; runs finished before the change
get no video). sweep.json keeps the grid of the latest invocation."""


def _same_grid(saved: dict | None, grid: dict) -> bool:
    """Whether a sweep.json's grid is this grid (fields added since it was written at defaults; the
    OUTPUT_FIELDS aside)."""
    if saved is None:
        return False
    try:
        saved = Sweep.from_dict(saved).to_dict()
    except ConfigError:
        return False
    return all(saved[k] == grid[k] for k in grid if k not in OUTPUT_FIELDS)


def _reached(folder: Path, trial: Trial, rung: int | None) -> bool:
    """Whether the trial's run has finished, or (rung given) has been evaluated at the rung."""
    run = RunDirectory(folder / "runs" / trial.name)
    if run.final_evaluation_json.is_file():
        return True
    if rung is None:
        return False
    from .run_dir import read_csv

    return any(row["step"] >= rung for row in read_csv(run.root / "evaluations.csv"))


def rung_score(evaluations: list[dict], rung: int) -> float:
    """A run's score at a rung: the mean return of its evaluations in the second half of the steps
    up to the rung (rung / 2 < step <= rung); nan without any. Late evaluations count, early luck
    and a collapse before the rung both show."""
    returns = [row["mean_return"] for row in evaluations if rung / 2 < row["step"] <= rung]
    return float(sum(returns) / len(returns)) if returns else float("nan")


def _promote(sweep: Sweep, folder: Path, alive: list[Trial], rung: int, errors: dict) -> list[Trial]:
    """The trials of the candidates that go on from a rung, the best sweep.keep fraction of each
    task and variant by the mean of their seeds' rung scores (a candidate with an errored or
    unscored seed ranks last); records the rung in halving.csv."""
    import math

    from .run_dir import read_csv

    by_candidate: dict[str, list[Trial]] = {}
    for trial in alive:
        by_candidate.setdefault(trial.candidate, []).append(trial)
    scores = {}
    for name, group in by_candidate.items():
        values = [rung_score(read_csv(folder / "runs" / t.name / "evaluations.csv"), rung) for t in group]
        bad = any(t.name in errors for t in group) or any(math.isnan(v) for v in values)
        scores[name] = float("-inf") if bad else sum(values) / len(values)
    kept = set()
    for task, variant in itertools.product(sweep.tasks, sweep.variants):
        names = [n for n, g in by_candidate.items() if (g[0].task, g[0].variant) == (task, variant)]
        names.sort(key=lambda n: -scores[n])
        kept |= set(names[: max(1, math.ceil(len(names) * sweep.keep - 1e-9))])
    path = folder / "halving.csv"
    table = {row["candidate"]: row for row in read_text_csv(path)}
    for name, group in by_candidate.items():
        row = table.setdefault(
            name,
            {
                "candidate": name,
                "task": group[0].task,
                "variant": group[0].variant,
                "overrides": json.dumps(group[0].overrides, sort_keys=True),
                "seeds": len(group),
            },
        )
        row[f"score_at_{rung}"] = round(scores[name], 3) if math.isfinite(scores[name]) else ""
        row["stopped_at"] = "" if name in kept else rung
    columns = ["candidate", "task", "variant", "overrides", "seeds"]
    columns += [f"score_at_{r}" for r in sweep.rungs] + ["stopped_at"]
    ordered = sorted(
        table.values(), key=lambda r: [-_as_float(r.get(f"score_at_{x}")) for x in reversed(sweep.rungs)]
    )
    write_csv(path, columns, [{c: row.get(c, "") for c in columns} for row in ordered])
    return [t for t in alive if t.candidate in kept]


def _as_float(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("-inf")


def _fit(sweep, folder, pending, cpus_per_trial, address, num_cpus, device, pause_at=None) -> dict[str, str]:
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")  # no result files per trial
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # with verbose=0: no progress tables
    started_ray = _init_ray(address, num_cpus)
    import ray
    from ray import tune

    logging.getLogger("ray.tune").setLevel(logging.CRITICAL)  # errors are reported in trials.csv
    params = [
        {
            "trial": dataclasses.asdict(t),
            "run_dir": str((folder / "runs" / t.name).resolve()),
            "lock": str((folder / "locks" / f"{t.name}.lock").resolve()),
            "threads": cpus_per_trial,
            "device": device,
            "final_episodes": sweep.final_episodes,
            "video": sweep.video,
            "pause_at": pause_at,
            "diagnostics": sweep.diagnostics,
        }
        for t in pending
    ]
    tuner = tune.Tuner(
        tune.with_resources(_run_trial, {"cpu": cpus_per_trial}),
        param_space={"params": tune.grid_search(params)},
        tune_config=tune.TuneConfig(
            reuse_actors=False, trial_name_creator=_tune_name, trial_dirname_creator=_tune_name
        ),
        run_config=tune.RunConfig(
            name=time.strftime("%Y%m%d-%H%M%S"),
            storage_path=str((folder / "tune").resolve()),
            failure_config=tune.FailureConfig(max_failures=0, fail_fast=False),
            verbose=0,
        ),
    )
    try:
        results = tuner.fit()
    finally:
        if started_ray:
            ray.shutdown()
    errors = {}
    for result in results:
        if result.error is not None:
            name = Trial(**result.config["params"]["trial"]).name
            errors[name] = _error_line(result.error)
            if (folder / "runs" / name / "error.txt").is_file():  # not an error of ours: a bug
                errors[name] += f" (traceback in runs/{name}/error.txt)"
    return errors


def _tune_name(tune_trial) -> str:
    return Trial(**tune_trial.config["params"]["trial"]).name


def _error_line(error: BaseException) -> str:
    cause = getattr(error, "cause", None) or error
    text = str(cause).strip().splitlines()
    return f"{type(cause).__name__}: {text[-1] if text else ''}"[:500]


def _trial_row(folder: Path, trial: Trial, error: str | None, stopped_at: int | None = None) -> dict:
    final = read_json(RunDirectory(folder / "runs" / trial.name).final_evaluation_json)
    status = (
        "finished" if final is not None else "errored" if error else "stopped" if stopped_at else "unfinished"
    )
    return {
        "name": trial.name,
        "task": trial.task,
        "variant": trial.variant,
        "scale": trial.scale,
        "seed": trial.seed,
        "overrides": json.dumps(trial.overrides, sort_keys=True),
        "status": status,
        "stopped_at": stopped_at or "",
        "final_mean_return": round(final["final_mean_return"], 3) if final else "",
        "error": error or "",
    }


def main_command() -> str:
    """The command line that started this process (recorded in sweep.json)."""
    return " ".join(["python", "-m", "rbf_tutorial", *sys.argv[1:]]) if sys.argv else ""
