"""Command line: `python -m rbf_tutorial train | evaluate | render` (see --help on each)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .presets import PAPER_TASKS, SCALES, VARIANTS


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m rbf_tutorial", description="Train, evaluate and render Rainbow RBF-DQN agents."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser(
        "train",
        help="train an agent and write a run directory",
        description="Train one (task, variant, scale, seed) and write its run "
        "directory: config, CSV logs, learning curve, checkpoints, rollout video.",
    )
    train.add_argument(
        "task",
        nargs="?",
        default="Pendulum-v1",
        help=f"a preset task ({', '.join(PAPER_TASKS)}); default Pendulum-v1",
    )
    train.add_argument(
        "--variant",
        default="rainbow",
        help=f"one of {', '.join(VARIANTS)}, or components joined by '_' (default rainbow)",
    )
    train.add_argument("--scale", default="cpu", choices=SCALES, help="preset scale (default cpu)")
    train.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    train.add_argument("--steps", type=int, default=None, help="environment steps (default: the preset's)")
    train.add_argument("--out", default="runs", help="parent directory of run directories (default runs/)")
    train.add_argument(
        "--resume", action="store_true", help="continue the run in the directory from its last checkpoint"
    )
    train.add_argument("--device", default="auto", help="auto (CUDA when present), cpu or cuda")
    train.add_argument(
        "--final-episodes",
        type=int,
        default=100,
        help="greedy episodes of the final evaluation (default 100)",
    )
    train.add_argument("--no-video", action="store_true", help="skip the rollout video")
    train.add_argument("--quiet", action="store_true", help="no progress bar")

    evaluate = sub.add_parser("evaluate", help="greedy evaluation of a checkpoint")
    evaluate.add_argument("checkpoint", help="a .pt file written by training")
    evaluate.add_argument("--episodes", type=int, default=100, help="greedy episodes (default 100)")
    evaluate.add_argument("--seed", type=int, default=None, help="first evaluation seed")
    evaluate.add_argument("--device", default="auto")

    render = sub.add_parser("render", help="render a greedy rollout of a checkpoint to a video")
    render.add_argument("checkpoint", help="a .pt file written by training")
    render.add_argument("--out", default="rollout.mp4", help="video path (.mp4 or .gif)")
    render.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    render.add_argument("--max-steps", type=int, default=1000, help="at most this many steps")
    render.add_argument("--device", default="auto")
    summarize = sub.add_parser(
        "summarize",
        help="table of the run directories under a folder",
        description="For each run directory: final evaluation, and the first "
        "evaluation step (and training seconds) at which the mean return reached "
        "--threshold. Writes summary.csv beside the runs.",
    )
    summarize.add_argument("folder", help="a folder of run directories (e.g. data/pendulum_cpu)")
    summarize.add_argument("--threshold", type=float, default=-200.0, help="return threshold (default -200)")
    return parser


def render_checkpoint(agent, out: Path, seed: int = 0, max_steps: int = 1000) -> tuple[Path, float, int]:
    """Greedy rollout of agent on its task, written with mediapy: (path, return, frames)."""
    from .render import env_fps, make_render_env, rollout_frames, write_video

    env = make_render_env(agent.env_id, **agent.env_kwargs)
    try:
        frames, total = rollout_frames(env, lambda o: agent.predict(o), max_steps=max_steps, seed=seed)
        write_video(out, frames, fps=env_fps(env))
    finally:
        env.close()
    return Path(out), total, len(frames)


def cmd_train(args) -> int:
    from . import RBFDQN, preset
    from .plotting import save_learning_curve
    from .trainer import RunDirectory

    config = preset(args.task, args.variant, args.scale)
    steps = args.steps or config.total_steps
    run_dir = Path(args.out) / f"{args.task}_{args.variant}_{args.scale}_seed{args.seed}"
    print(
        f"training {args.variant} on {args.task} at {args.scale} scale, seed {args.seed}, "
        f"{steps} steps -> {run_dir}"
    )
    agent = RBFDQN(config, seed=args.seed, device=args.device)
    agent.learn(steps, run_dir=run_dir, progress_bar=not args.quiet, resume=args.resume)
    run = RunDirectory(run_dir)
    curve = save_learning_curve(
        run_dir,
        run_dir / "learning_curve.png",
        title=f"{args.variant} RBF-DQN on {args.task} ({args.scale}, seed {args.seed})",
    )
    returns = agent.evaluate(args.final_episodes)
    summary = {
        "task": args.task,
        "variant": args.variant,
        "scale": args.scale,
        "seed": args.seed,
        "steps": agent.num_timesteps,
        "train_seconds": round(agent.elapsed_seconds, 1),
        "final_episodes": len(returns),
        "final_mean_return": float(returns.mean()),
        "final_std_return": float(returns.std()),
    }
    (run_dir / "final_evaluation.json").write_text(json.dumps(summary, indent=2))
    print(
        f"final greedy return over {len(returns)} episodes: {returns.mean():.1f} +- {returns.std():.1f} "
        f"({agent.elapsed_seconds:.0f} s of training)"
    )
    print(f"learning curve: {curve} and {run.evaluations_csv}; checkpoint: {run.final}")
    if not args.no_video:
        video, total, n = render_checkpoint(agent, run_dir / "rollout.mp4", seed=args.seed)
        print(f"rollout video: {video} ({n} frames, return {total:.1f})")
    return 0


def cmd_evaluate(args) -> int:
    from . import RBFDQN

    agent = RBFDQN.load(args.checkpoint, device=args.device)
    returns = agent.evaluate(args.episodes, seed=args.seed)
    print(
        json.dumps(
            {
                "checkpoint": str(args.checkpoint),
                "task": agent.env_id,
                "steps": agent.num_timesteps,
                "episodes": len(returns),
                "mean_return": float(returns.mean()),
                "std_return": float(returns.std()),
            },
            indent=2,
        )
    )
    return 0


def cmd_render(args) -> int:
    from . import RBFDQN

    agent = RBFDQN.load(args.checkpoint, device=args.device)
    video, total, n = render_checkpoint(agent, Path(args.out), args.seed, args.max_steps)
    print(f"wrote {video}: {n} frames, return {total:.1f}")
    return 0


def cmd_summarize(args) -> int:
    import csv

    from .trainer import read_csv, steps_to_threshold

    folder = Path(args.folder)
    runs = sorted(p.parent for p in folder.glob("*/evaluations.csv"))
    if not runs:
        raise ValueError(f"no run directories (with evaluations.csv) under {folder}")
    rows = []
    for run in runs:
        config = json.loads((run / "config.json").read_text())
        final_path = run / "final_evaluation.json"
        final = json.loads(final_path.read_text()) if final_path.is_file() else {}
        evaluations = read_csv(run / "evaluations.csv")
        step, seconds = steps_to_threshold(evaluations, args.threshold)
        rows.append(
            {
                "run": run.name,
                "task": config["task"],
                "variant": config["extra"].get("variant", ""),
                "scale": config["extra"].get("scale", ""),
                "seed": final.get("seed", ""),
                "steps": int(evaluations[-1]["step"]),
                "train_seconds": final.get("train_seconds", ""),
                f"step_to_{args.threshold:g}": step,
                f"seconds_to_{args.threshold:g}": seconds,
                "final_episodes": final.get("final_episodes", ""),
                "final_mean_return": round(final["final_mean_return"], 1) if final else "",
                "final_std_return": round(final["final_std_return"], 1) if final else "",
            }
        )
    out = folder / "summary.csv"
    with open(out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    keys = list(rows[0])
    print(" | ".join(keys))
    for row in rows:
        print(" | ".join(str(row[k]) for k in keys))
    print(f"wrote {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from .agent import TrainingDiverged

    args = _parser().parse_args(argv)
    commands = {
        "train": cmd_train,
        "evaluate": cmd_evaluate,
        "render": cmd_render,
        "summarize": cmd_summarize,
    }
    try:
        return commands[args.command](args)
    except (ValueError, TrainingDiverged, RuntimeError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: the last checkpoint and logs are kept; continue with --resume", file=sys.stderr)
        return 130
