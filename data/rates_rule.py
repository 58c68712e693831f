"""The rates rule of a one-seed rates grid at cpu scale (BipedalWalker, Ant, Humanoid), from the grid's files.

    python data/rates_rule.py data/bipedalwalker_cpu_rates
    python data/rates_rule.py data/ant_humanoid_cpu_rates

The folder is a sweep's output (sweep.json, runs/*/): two candidates per task, the paper's rates and
Hopper's (lr 3e-4, lr_location 3e-5), one seed. Per run: its evaluations up to the rung, the rung score
(the sweep's own `rung_score`: the mean evaluation return over rung / 2 < step <= rung), the last and
best evaluations, the 100-episode final where the run went on, and the median of Q over the discounted
Monte-Carlo return (where the returns are positive) over the second half up to the rung. Then the rule
the grid files state, written before their trials ran: with a and b the rung scores at the paper's and
at Hopper's rates, the preset takes Hopper's rates if b - a > 0.57 x max(|a|, |b|, 100); otherwise it
keeps the paper's.
"""

import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from rbf_tutorial.run_dir import read_csv, read_json  # noqa: E402
from rbf_tutorial.sweep import rung_score  # noqa: E402

SPREAD = 0.57  # one standard deviation of the difference of two one-seed rung scores, relative to their size
FLOOR = 100.0  # scores near zero do not decide on a small gap
HOPPER_RATES = {"lr": 3e-4, "lr_location": 3e-5}
RATE_NAMES = {"paper": "the paper's", "hopper": "Hopper's"}


def threshold(a: float, b: float) -> float:
    return SPREAD * max(abs(a), abs(b), FLOOR)


def q_over_mc(diagnostics: list[dict], low: float, high: float) -> float:
    values = [
        r["q_mean"] / r["mc_return_mean"]
        for r in diagnostics
        if low < r["step"] <= high and r["mc_return_mean"] > 0
    ]
    return statistics.median(values) if values else float("nan")


def describe(run: Path, rung: int) -> tuple[str, float]:
    evaluations = read_csv(run / "evaluations.csv")
    score = rung_score(evaluations, rung)
    returns = [(int(r["step"]), r["mean_return"]) for r in evaluations]
    upto = ", ".join(f"{value:.0f}" for step, value in returns if step <= rung)
    best_step, best = max(returns, key=lambda sv: sv[1])
    last_step, last = returns[-1]
    diagnostics = run / "diagnostics.csv"
    ratio = q_over_mc(read_csv(diagnostics), rung / 2, rung) if diagnostics.is_file() else float("nan")
    line = (
        f"  {run.name}\n    evaluations to {rung // 1000}k: {upto}\n    rung score {score:.1f}; "
        f"Q / MC median over {rung // 2000}k-{rung // 1000}k {ratio:.2f}; last {last:.1f} at {last_step}; "
        f"best {best:.1f} at {best_step}"
    )
    final = read_json(run / "final_evaluation.json")
    if final is not None:
        line += (
            f"\n    final {final['final_mean_return']:.1f} +- {final['final_std_return']:.1f} "
            f"({final['final_episodes']} episodes at {final['steps']})"
        )
    elif last_step > rung:
        line += "\n    unfinished (no final evaluation)"
    return line, score


def main(folder: Path) -> None:
    grid = json.loads((folder / "sweep.json").read_text())["grid"]
    (rung,) = grid["rungs"]
    by_task: dict[str, dict[str, tuple[str, float]]] = {}
    for run in sorted((folder / "runs").iterdir()):
        config = json.loads((run / "config.json").read_text())
        hopper = all(config[name] == value for name, value in HOPPER_RATES.items())
        by_task.setdefault(config["task"], {})["hopper" if hopper else "paper"] = describe(run, rung)
    for task, runs in by_task.items():
        print(f"{task} (rung at {rung})")
        for key in ("paper", "hopper"):
            print(runs[key][0] if key in runs else f"  no run at {RATE_NAMES[key]} rates in this folder")
        if len(runs) < 2:
            print("  rule: not decided from this folder (a run is missing)")
            continue
        a, b = runs["paper"][1], runs["hopper"][1]
        verdict = "Hopper's rates" if b - a > threshold(a, b) else "the paper's rates"
        rule = f"0.57 x max(|a|, |b|, 100) = {threshold(a, b):.1f}"
        print(f"  rule: b - a = {b - a:.1f} against {rule}: {verdict}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent / "bipedalwalker_cpu_rates")
