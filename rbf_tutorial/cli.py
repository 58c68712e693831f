"""Command line: `python -m rbf_tutorial train | evaluate | render | export | diagnose | summarize | sweep |
report` (see --help on each).

Errors the package raises on purpose (bad input, an unusable checkpoint or run directory, diverged
training) print as one `error: ...` line with exit status 2; anything else is a bug and prints its
traceback. --debug prints the traceback of every error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
import traceback
from pathlib import Path

from .config import SCALES, Config
from .diagnostics import Diagnostics
from .envs import TASKS
from .errors import ConfigError, RBFTutorialError
from .rbfdqn import RBFDQN
from .render import render_rollout
from .run_dir import RunDirectory, summarize
from .variants import VARIANTS


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


THREADS_HELP = (
    "torch CPU threads (default: 1 at quick and cpu scale, where training measured faster than with 2 and "
    "evaluation, measured beside training, far faster; torch's default otherwise)"
)


def _set_threads(threads: int | None, scale: str) -> int | None:
    """Set torch's CPU threads for a command: `threads` if given, else 1 at quick and cpu scale, where
    one thread trains faster than two (data/benchmarks/throughput*.csv) and a greedy step, one
    observation through small networks, has nothing to split; a second thread only competes with
    whatever else runs (DESIGN.md 8.36). Other scales keep the process's setting (so a paper-scale checkpoint
    after a cpu-scale one in `diagnose` keeps one thread). Returns the number set."""
    threads = threads or (1 if scale in ("quick", "cpu") else None)
    if threads:
        import torch

        torch.set_num_threads(threads)
    return threads


def _parser() -> argparse.ArgumentParser:
    # --debug before or after the command: the subcommands' copy only sets it when given
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help="print the full traceback of any error",
    )
    parser = argparse.ArgumentParser(
        prog="python -m rbf_tutorial", description="Train, evaluate and render Rainbow RBF-DQN agents."
    )
    parser.add_argument("--debug", action="store_true", help="print the full traceback of any error")
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser(
        "train",
        parents=[common],
        help="train an agent and write a run directory",
        description="Train one (task, variant, scale, seed) and write its run directory: config, CSV "
        "logs, checkpoints, learning curve, final evaluation, rollout video.",
    )
    train.add_argument(
        "task",
        nargs="?",
        default=None,
        help=f"a preset task ({', '.join(TASKS)}); default Pendulum-v1",
    )
    train.add_argument(
        "--variant",
        default=None,
        help=f"one of {', '.join(VARIANTS)}, or components joined by '_' (default rainbow)",
    )
    train.add_argument("--scale", default=None, choices=SCALES, help="preset scale (default cpu)")
    train.add_argument(
        "--config",
        default=None,
        metavar="CONFIG_JSON",
        help="train exactly the Config in this file (a run directory's config.json, its notes included) "
        "instead of a preset: remakes a recorded run after the presets have changed. The seed defaults to "
        "the run.json beside it (else the folder name's _seedN, else 0); the run directory takes the "
        "folder's name with the seed's suffix; custom-scale configs train on one thread",
    )
    train.add_argument(
        "--seed", type=int, default=None, help="random seed (default 0; with --config the recorded one)"
    )
    train.add_argument(
        "--steps",
        type=_positive_int,
        default=None,
        help="environment steps (default: the preset's, or with --config the recorded config's)",
    )
    train.add_argument("--out", default="runs", help="parent directory of run directories (default runs/)")
    train.add_argument(
        "--resume", action="store_true", help="continue the run in the directory from its last checkpoint"
    )
    train.add_argument(
        "--without-buffer",
        action="store_true",
        help="with --resume: continue with an empty replay buffer (when the buffer file is lost)",
    )
    train.add_argument("--device", default="auto", help="auto (CUDA when present), cpu or cuda")
    train.add_argument("--threads", type=_positive_int, default=None, help=THREADS_HELP)
    train.add_argument(
        "--final-episodes",
        type=_positive_int,
        default=100,
        help="greedy episodes of the final evaluation (default 100)",
    )
    train.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a Config field (a JSON value, e.g. compile=true, lr=1e-4); repeatable; the run "
        "directory's name then carries it, as a sweep's trials do",
    )
    train.add_argument(
        "--diagnostics",
        action="store_true",
        help="after every evaluation, measure Q against Monte-Carlo returns, centroid spread, gradient "
        "norms and terminal share into diagnostics.csv (rbf_tutorial/diagnostics.py)",
    )
    train.add_argument("--no-video", action="store_true", help="skip the rollout video")
    train.add_argument("--quiet", action="store_true", help="no progress bar")

    evaluate = sub.add_parser("evaluate", parents=[common], help="greedy evaluation of a checkpoint")
    evaluate.add_argument("checkpoint", help="a .pt file written by training")
    evaluate.add_argument("--episodes", type=_positive_int, default=100, help="greedy episodes (default 100)")
    evaluate.add_argument("--seed", type=int, default=None, help="first evaluation seed")
    evaluate.add_argument("--device", default="auto")
    evaluate.add_argument("--threads", type=_positive_int, default=None, help=THREADS_HELP)

    render = sub.add_parser(
        "render", parents=[common], help="render a greedy rollout of a checkpoint to a video"
    )
    render.add_argument("checkpoint", help="a .pt file written by training")
    render.add_argument("--out", default="rollout.mp4", help="video path (.mp4 or .gif)")
    render.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    render.add_argument("--max-steps", type=_positive_int, default=1000, help="at most this many steps")
    render.add_argument("--device", default="auto")
    render.add_argument("--threads", type=_positive_int, default=None, help=THREADS_HELP)

    export = sub.add_parser(
        "export",
        parents=[common],
        help="write a checkpoint's policy alone: the small file to ship",
        description="Copy a checkpoint without its target network and optimiser state (about a quarter "
        "of the size): it loads with RBFDQN.load and plays exactly as the original, but does not resume "
        "a run (see RBFDQN.state_dict(policy_only=True)).",
    )
    export.add_argument("checkpoint", help="a .pt file written by training")
    export.add_argument("out", help="the .pt file to write")

    sweep = sub.add_parser(
        "sweep",
        parents=[common],
        help="run a grid of tasks x variants x overrides x seeds on Ray Tune",
        description="Run every (task, variant, overrides, seed) of a grid as a normal training run under "
        "OUT/runs/, two trials side by side on a 2-core machine (one CPU and one torch thread each), or on "
        "a Ray cluster with --address. The grid comes from the flags or from a sweep file (TOML or JSON).",
    )
    sweep.add_argument("file", nargs="?", help="a sweep file (.toml or .json), instead of the grid flags")
    sweep.add_argument("--out", required=True, help="the sweep folder")
    sweep.add_argument("--tasks", nargs="+", help="preset tasks")
    sweep.add_argument("--variants", nargs="+", help="variants")
    sweep.add_argument("--seeds", nargs="+", type=int, help="seeds")
    sweep.add_argument("--scale", default=None, choices=SCALES, help="preset scale (default cpu)")
    sweep.add_argument(
        "--steps", type=_positive_int, default=None, help="steps per run (default: the presets')"
    )
    sweep.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE[,VALUE]",
        help="a Config field and the values to try (JSON values; commas separate them); repeatable",
    )
    sweep.add_argument(
        "--resume",
        action="store_true",
        help="finish the sweep in --out (same grid; video, diagnostics, threshold and compare may change)",
    )
    sweep.add_argument(
        "--cpus-per-trial", type=_positive_int, default=1, help="CPUs and torch threads per trial"
    )
    sweep.add_argument(
        "--address", default=None, help="a Ray cluster to run on (default $RAY_ADDRESS, else local)"
    )
    sweep.add_argument(
        "--num-cpus", type=_positive_int, default=None, help="CPUs of a local Ray (default all)"
    )
    sweep.add_argument("--final-episodes", type=_positive_int, default=None, help="final evaluation episodes")
    sweep.add_argument("--video", action="store_true", help="render each run's rollout video")
    sweep.add_argument(
        "--diagnostics",
        action="store_true",
        help="each trial writes diagnostics.csv (see train --diagnostics)",
    )
    sweep.add_argument(
        "--rungs",
        nargs="+",
        type=_positive_int,
        default=None,
        help="successive halving: the steps at which the best --keep fraction of candidates go on",
    )
    sweep.add_argument(
        "--keep", type=float, default=None, help="the fraction promoted at each rung (default 1/3)"
    )
    sweep.add_argument("--threshold", type=float, default=None, help="the report's return threshold")
    sweep.add_argument("--compare", nargs=2, default=None, metavar=("A", "B"), help="the report's P(A > B)")

    report = sub.add_parser(
        "report",
        parents=[common],
        help="tables and figures of a sweep (IQM and bootstrap intervals, curves)",
        description="Per (task, variant): final return as IQM with a bootstrap 95%% interval and mean "
        "+- 95%% interval, steps and seconds to --threshold, P(A > B) for --compare A B, learning curves "
        "against steps and against training seconds. Writes FOLDER/report/.",
    )
    report.add_argument("folder", help="a sweep folder (or any folder of run directories)")
    report.add_argument(
        "--threshold", type=float, default=None, help="return threshold (default: the sweep's)"
    )
    report.add_argument("--compare", nargs=2, default=None, metavar=("A", "B"), help="variants to compare")

    diagnose = sub.add_parser(
        "diagnose",
        parents=[common],
        help="diagnostics of checkpoints: Q against Monte-Carlo returns, centroids, gradients",
        description="For each checkpoint (with its replay buffer when one lies beside it): the row of "
        "rbf_tutorial/diagnostics.py, printed as JSON and, with --out, written as a CSV.",
    )
    diagnose.add_argument("checkpoints", nargs="+", help=".pt files written by training (or run directories)")
    diagnose.add_argument("--episodes", type=_positive_int, default=5, help="greedy episodes (default 5)")
    diagnose.add_argument(
        "--max-missing",
        type=float,
        default=0.01,
        help="the share of its weight a compared Monte-Carlo return may miss: the greedy episodes play "
        "on past the time limit until gamma^steps falls below it (default 0.01)",
    )
    diagnose.add_argument(
        "--before-termination",
        action="store_true",
        help="also: Q against the return 100, 50, 20, 10 and 1 steps before each termination (a fall) "
        "of the same greedy episodes, a second JSON line per checkpoint (not in --out)",
    )
    diagnose.add_argument("--out", default=None, help="a CSV file for the rows")
    diagnose.add_argument("--device", default="auto")
    diagnose.add_argument("--threads", type=_positive_int, default=None, help=THREADS_HELP)

    summary = sub.add_parser(
        "summarize",
        parents=[common],
        help="table of the run directories under a folder",
        description="For each run directory: final evaluation, and the first evaluation step (and "
        "seconds) at which the mean return reached --threshold. Writes summary.csv beside the runs.",
    )
    summary.add_argument("folder", help="a folder of run directories (e.g. data/pendulum_cpu)")
    summary.add_argument("--threshold", type=float, default=-200.0, help="return threshold (default -200)")
    return parser


def _recorded_config(args) -> tuple[Config, str, int]:
    """`train --config`: the Config in a file, the run directory's name and the seed."""
    flags = (("TASK", args.task), ("--variant", args.variant), ("--scale", args.scale))
    given = [flag for flag, value in flags if value is not None]
    if args.set:
        given.append("--set")
    if given:
        raise ConfigError(
            f"train --config takes the whole Config from {args.config}; leave out {', '.join(given)} "
            "(accepted beside it: --seed, --steps, --out and the run options)"
        )
    path = Path(args.config)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise ConfigError(f"--config {path}: not a readable JSON file ({error})") from error
    if not isinstance(data, dict):
        kind = type(data).__name__
        raise ConfigError(f"--config {path}: expected a JSON object of Config fields, got {kind}")
    try:
        config = Config.from_dict(data)  # validates
    except ConfigError as error:
        raise ConfigError(f"--config {path}: {error}") from error
    name = path.parent.name if path.name == "config.json" and path.parent.name else path.stem
    # the recorded seed: the run.json beside the file, else the name's _seedN suffix, else 0
    named = re.search(r"_seed(\d+)$", name)
    recorded_seed = int(named.group(1)) if named else 0
    run_json = path.with_name("run.json")
    if run_json.is_file():
        try:
            recorded_seed = json.loads(run_json.read_text()).get("seed", recorded_seed)
        except (ValueError, AttributeError) as error:
            raise ConfigError(f"{run_json}: not a run.json object ({error})") from error
        if not isinstance(recorded_seed, int) or isinstance(recorded_seed, bool):
            raise ConfigError(f"{run_json}: its seed must be an integer, got {recorded_seed!r}")
    seed = recorded_seed if args.seed is None else args.seed
    if args.steps is not None:  # the run's length is its budget, as in a sweep
        config = dataclasses.replace(config, total_steps=args.steps)
    if named:  # the run directory's name says its seed
        name = name[: named.start()]
    return config, f"{name}_seed{seed}", seed


def cmd_train(args) -> int:
    from .sweep import Sweep, parse_overrides

    if args.config is not None:
        config, name, seed = _recorded_config(args)
    else:
        overrides = parse_overrides(args.set)
        for key, values in overrides.items():
            if len(values) != 1:
                raise ConfigError(
                    f"--set {key}: train takes one value per field, got {values} (a grid: sweep)"
                )
        # a one-trial grid: the same checks, config and run-directory name as a sweep's trial
        seed = 0 if args.seed is None else args.seed
        task, variant = args.task or "Pendulum-v1", args.variant or "rainbow"
        grid = Sweep([task], [variant], [seed], args.scale or "cpu", args.steps, overrides)
        trial = grid.trials()[0]
        config, name = trial.config(), trial.name
    steps = config.total_steps
    # threads by the preset's scale: a --set of a size makes the config's scale "custom", and a recorded
    # custom config was one of a cpu-scale grid's trials (one thread each)
    scale = (args.scale or "cpu") if args.config is None else config.scale
    threads = _set_threads(args.threads, "cpu" if scale == "custom" else scale)
    run = RunDirectory(Path(args.out) / name)
    print(
        f"training {config.variant} on {config.task} at {config.scale} scale, seed {seed}, "
        f"{steps} steps, {threads or 'all'} torch thread(s) -> {run.root}"
    )
    agent = RBFDQN(config, seed=seed, device=args.device)
    agent.learn(
        steps,
        callback=Diagnostics(run.root / "diagnostics.csv") if args.diagnostics else None,
        run_dir=run.root,
        progress_bar=not args.quiet,
        resume=args.resume,
        resume_buffer=not args.without_buffer,
        final_episodes=args.final_episodes,
        video=not args.no_video,
    )
    final = json.loads(run.final_evaluation_json.read_text())
    print(
        f"final greedy return over {final['final_episodes']} episodes: {final['final_mean_return']:.1f} "
        f"+- {final['final_std_return']:.1f} ({final['train_seconds']:.0f} s of training, "
        f"{final['wall_seconds']:.0f} s with its evaluations)"
    )
    print(f"learning curve: {run.learning_curve_png} and {run.evaluations_csv}; checkpoint: {run.final}")
    if not args.no_video:
        print(f"rollout video: {run.rollout_mp4}")
    return 0


def cmd_diagnose(args) -> int:
    from .checkpoint import buffer_path
    from .diagnostics import DIAGNOSTIC_FIELDS, before_termination, greedy_episodes, horizon, measure
    from .run_dir import write_csv

    rows = []
    for given in args.checkpoints:
        path = Path(given)
        if path.is_dir():  # a run directory: its latest checkpoint
            path = RunDirectory(path).last
        agent = RBFDQN.load(path, device=args.device)
        _set_threads(args.threads, agent.config.scale)
        if buffer_path(path).is_file():
            agent.load_buffer(buffer_path(path))
        played = greedy_episodes(
            agent, args.episodes, past_limit=horizon(agent.config.gamma, args.max_missing)
        )
        row = {"checkpoint": str(given)} | measure(agent, args.episodes, args.max_missing, played=played)
        rows.append(row)
        print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}))
        if args.before_termination:  # the same episodes; terminations past the time limit are left out
            falls = before_termination(played, agent.config.gamma)
            falls = {
                k: [round(x, 2) for x in v] if k in ("q", "mc_return", "gap_sd") else v
                for k, v in falls.items()
            }
            print(json.dumps({"checkpoint": str(given)} | falls))
    if args.out:
        write_csv(args.out, ["checkpoint", *DIAGNOSTIC_FIELDS], rows)
    return 0


def cmd_evaluate(args) -> int:
    agent = RBFDQN.load(args.checkpoint, device=args.device)
    _set_threads(args.threads, agent.config.scale)
    returns = agent.evaluate(args.episodes, seed=args.seed)
    result = {
        "checkpoint": str(args.checkpoint),
        "task": agent.env_id,
        "variant": agent.config.variant,
        "scale": agent.config.scale,
        "steps": agent.num_timesteps,
        "episodes": len(returns),
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std()),
    }
    print(json.dumps(result, indent=2))
    return 0


def cmd_render(args) -> int:
    agent = RBFDQN.load(args.checkpoint, device=args.device)
    _set_threads(args.threads, agent.config.scale)
    video, total, n = render_rollout(agent, Path(args.out), args.seed, args.max_steps)
    print(f"wrote {video}: {n} frames, return {total:.1f}")
    return 0


def cmd_export(args) -> int:
    from .checkpoint import buffer_path

    source, out = Path(args.checkpoint), Path(args.out)
    if out.resolve() == source.resolve():
        raise ConfigError(f"export would overwrite {source}: give another output path")
    if buffer_path(out).exists():  # it would sit beside a file that has no target network to match it
        raise ConfigError(
            f"a replay buffer lies beside {out} ({buffer_path(out)}): export to a path without one"
        )
    agent = RBFDQN.load(source, device="cpu")
    agent.save(out, policy_only=True)
    print(
        f"wrote {out}: the policy of {agent.env_id} at step {agent.num_timesteps} "
        f"({out.stat().st_size / 1e6:.1f} MB, from {source.stat().st_size / 1e6:.1f} MB)"
    )
    return 0


def cmd_summarize(args) -> int:
    rows = summarize(args.folder, args.threshold)
    keys = list(rows[0])
    print(" | ".join(keys))
    for row in rows:
        print(" | ".join(str(row[k]) for k in keys))
    print(f"wrote {Path(args.folder) / 'summary.csv'}")
    return 0


def cmd_sweep(args) -> int:
    from .sweep import Sweep, main_command, parse_overrides, run_sweep

    flags = {"tasks": args.tasks, "variants": args.variants, "seeds": args.seeds}
    options = {
        "scale": args.scale,
        "steps": args.steps,
        "final_episodes": args.final_episodes,
        "threshold": args.threshold,
        "compare": args.compare,
        "rungs": args.rungs,
        "keep": args.keep,
    }
    if args.file:
        if any(flags.values()) or args.set:
            raise ConfigError(
                "give the grid either as a sweep file or as --tasks/--variants/--seeds/--set, not both"
            )
        sweep = Sweep.from_file(args.file)
        switches = {k: True for k in ("video", "diagnostics") if getattr(args, k)}
        if any(v is not None for v in options.values()) or switches:
            changes = {k: v for k, v in options.items() if v is not None} | switches
            sweep = Sweep.from_dict(sweep.to_dict() | changes)
    else:
        missing = [f"--{k}" for k, v in flags.items() if not v]
        if missing:
            raise ConfigError(f"the grid needs {', '.join(missing)} (or a sweep file)")
        sweep = Sweep(
            **flags,
            overrides=parse_overrides(args.set),
            video=args.video,
            diagnostics=args.diagnostics,
            **{k: v for k, v in options.items() if v is not None},
        )
    trials = sweep.trials()
    print(
        f"sweep of {len(trials)} trials -> {args.out} ({args.cpus_per_trial} CPU and torch thread per trial)"
    )
    rows = run_sweep(
        sweep,
        args.out,
        resume=args.resume,
        cpus_per_trial=args.cpus_per_trial,
        address=args.address,
        num_cpus=args.num_cpus,
        command=main_command(),
    )
    statuses = ("finished", "stopped", "errored", "unfinished")
    counts = {status: sum(r["status"] == status for r in rows) for status in statuses}
    print(
        ", ".join(f"{n} {status}" for status, n in counts.items() if n or status != "stopped")
        + f"; table: {Path(args.out) / 'trials.csv'}"
    )
    for row in rows:
        if row["status"] == "errored":
            print(f"  {row['name']}: {row['error']}")
    return 0 if counts["finished"] + counts["stopped"] == len(rows) else 1


def cmd_report(args) -> int:
    from .report import build_report

    result = build_report(args.folder, threshold=args.threshold, compare=args.compare)
    print((result["folder"] / "summary.md").read_text())
    print(f"wrote {result['folder']}")
    return 0


COMMANDS = {
    "train": cmd_train,
    "evaluate": cmd_evaluate,
    "diagnose": cmd_diagnose,
    "render": cmd_render,
    "export": cmd_export,
    "summarize": cmd_summarize,
    "sweep": cmd_sweep,
    "report": cmd_report,
}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except (RBFTutorialError, PermissionError) as error:
        if args.debug:
            traceback.print_exc()
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: the last checkpoint and logs are kept; continue with --resume", file=sys.stderr)
        return 130
