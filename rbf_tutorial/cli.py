"""Command line: `python -m rbf_tutorial train | evaluate | render | summarize` (see --help on each).

Errors the package raises on purpose (bad input, an unusable checkpoint or run directory, diverged
training) print as one `error: ...` line with exit status 2; anything else is a bug and prints its
traceback. --debug prints the traceback of every error.
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from pathlib import Path

from .config import SCALES
from .envs import TASKS
from .errors import RBFTutorialError
from .presets import preset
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


def _parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="print the full traceback of any error")
    parser = argparse.ArgumentParser(
        prog="python -m rbf_tutorial",
        description="Train, evaluate and render Rainbow RBF-DQN agents.",
        parents=[common],
    )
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
        default="Pendulum-v1",
        help=f"a preset task ({', '.join(TASKS)}); default Pendulum-v1",
    )
    train.add_argument(
        "--variant",
        default="rainbow",
        help=f"one of {', '.join(VARIANTS)}, or components joined by '_' (default rainbow)",
    )
    train.add_argument("--scale", default="cpu", choices=SCALES, help="preset scale (default cpu)")
    train.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    train.add_argument(
        "--steps", type=_positive_int, default=None, help="environment steps (default: the preset's)"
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
    train.add_argument(
        "--final-episodes",
        type=_positive_int,
        default=100,
        help="greedy episodes of the final evaluation (default 100)",
    )
    train.add_argument("--no-video", action="store_true", help="skip the rollout video")
    train.add_argument("--quiet", action="store_true", help="no progress bar")

    evaluate = sub.add_parser("evaluate", parents=[common], help="greedy evaluation of a checkpoint")
    evaluate.add_argument("checkpoint", help="a .pt file written by training")
    evaluate.add_argument("--episodes", type=_positive_int, default=100, help="greedy episodes (default 100)")
    evaluate.add_argument("--seed", type=int, default=None, help="first evaluation seed")
    evaluate.add_argument("--device", default="auto")

    render = sub.add_parser(
        "render", parents=[common], help="render a greedy rollout of a checkpoint to a video"
    )
    render.add_argument("checkpoint", help="a .pt file written by training")
    render.add_argument("--out", default="rollout.mp4", help="video path (.mp4 or .gif)")
    render.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    render.add_argument("--max-steps", type=_positive_int, default=1000, help="at most this many steps")
    render.add_argument("--device", default="auto")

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


def cmd_train(args) -> int:
    config = preset(args.task, args.variant, args.scale)
    steps = args.steps or config.total_steps
    run = RunDirectory(Path(args.out) / f"{args.task}_{args.variant}_{args.scale}_seed{args.seed}")
    print(
        f"training {args.variant} on {args.task} at {args.scale} scale, seed {args.seed}, "
        f"{steps} steps -> {run.root}"
    )
    agent = RBFDQN(config, seed=args.seed, device=args.device)
    agent.learn(
        steps,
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
        f"+- {final['final_std_return']:.1f} ({final['train_seconds']:.0f} s of training)"
    )
    print(f"learning curve: {run.learning_curve_png} and {run.evaluations_csv}; checkpoint: {run.final}")
    if not args.no_video:
        print(f"rollout video: {run.rollout_mp4}")
    return 0


def cmd_evaluate(args) -> int:
    agent = RBFDQN.load(args.checkpoint, device=args.device)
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
    video, total, n = render_rollout(agent, Path(args.out), args.seed, args.max_steps)
    print(f"wrote {video}: {n} frames, return {total:.1f}")
    return 0


def cmd_summarize(args) -> int:
    rows = summarize(args.folder, args.threshold)
    keys = list(rows[0])
    print(" | ".join(keys))
    for row in rows:
        print(" | ".join(str(row[k]) for k in keys))
    print(f"wrote {Path(args.folder) / 'summary.csv'}")
    return 0


COMMANDS = {"train": cmd_train, "evaluate": cmd_evaluate, "render": cmd_render, "summarize": cmd_summarize}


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
