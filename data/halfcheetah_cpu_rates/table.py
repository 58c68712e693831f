"""The HalfCheetah rates table and the preset's rule, from the run directories' CSVs.

    python data/halfcheetah_cpu_rates/table.py [RUNS_FOLDER]   # default: this folder's runs/

Per run of the grid (data/sweeps/halfcheetah_cpu_rates.toml): the rung score at 100k (the sweep's
`rung_score`: the mean 10-episode evaluation over 50k < step <= 100k), the evaluation at 100k, the
best and last evaluations, the 100-episode final where the run went on to 200k, and the median of Q
over the discounted Monte-Carlo return from the diagnostics over 40k to 100k and over the whole run,
and the median share of centroid coordinates on an action bound over 40k to 100k.
Then the rule the grid file states: the yardstick is the spread between seeds 0 and 1 of one config
at the same rung (../halfcheetah_cpu_confirm_*), and the verdict follows from the rung scores.
"""

import json
import statistics
import sys
from pathlib import Path

from rbf_tutorial.run_dir import read_csv
from rbf_tutorial.sweep import rung_score

RUNG = 100_000
DATA = Path(__file__).resolve().parent.parent
HOPPER_RATES = "lr=0.0003_lr_location=3e-05"


def median_over(diag: list[dict], value, low: int, high: int) -> float:
    """The median of value(row) over the diagnostics rows with low <= step <= high where it is defined."""
    values = [v for r in diag if low <= r["step"] <= high and (v := value(r)) is not None]
    return statistics.median(values) if values else float("nan")


def q_over_mc(row: dict) -> float | None:
    """Q over the discounted Monte-Carlo return; undefined while the returns are not positive."""
    return row["q_mean"] / row["mc_return_mean"] if row["mc_return_mean"] > 0 else None


def yardstick(variant: str) -> float:
    """|rung score of seed 0 - seed 1| of one config (Hopper's rates) at the rung."""
    runs = sorted((DATA / f"halfcheetah_cpu_confirm_{variant}" / "runs").iterdir())
    scores = [
        rung_score(read_csv(d / "evaluations.csv"), RUNG) for d in runs if d.name.endswith(("seed0", "seed1"))
    ]
    return abs(scores[0] - scores[1])


def main(folder: Path) -> None:
    scores = {}
    for d in sorted(folder.iterdir()):
        cfg = json.loads((d / "config.json").read_text())
        evals = read_csv(d / "evaluations.csv")
        if not evals:
            print(f"{d.name}: no evaluation yet")
            continue
        diag = read_csv(d / "diagnostics.csv") if (d / "diagnostics.csv").is_file() else []
        rates = "Hopper's" if HOPPER_RATES in d.name else "paper's"
        score = rung_score(evals, RUNG)
        scores[cfg["variant"], rates] = score
        at_rung = next((r["mean_return"] for r in evals if r["step"] == RUNG), float("nan"))
        best = max(evals, key=lambda r: r["mean_return"])
        fin = d / "final_evaluation.json"
        if fin.is_file():
            f = json.loads(fin.read_text())
            final = f"{f['final_mean_return']:.1f} +- {f['final_std_return']:.1f}"
            final += f" (train {f['train_seconds']:.0f} s)"
        else:
            final = f"none (last evaluation at {evals[-1]['step']:.0f})"
        print(
            f"{cfg['variant']} {rates} rates (lr {cfg['lr']}, lr_location {cfg['lr_location']}): "
            f"rung score {score:.1f}; at 100k {at_rung:.0f}; "
            f"best {best['mean_return']:.0f} at {best['step']:.0f}, "
            f"last {evals[-1]['mean_return']:.0f} at {evals[-1]['step']:.0f}; final {final}; "
            f"Q/MC median 40k-100k {median_over(diag, q_over_mc, 40_000, RUNG):.2f}, "
            f"whole run {median_over(diag, q_over_mc, 0, 10**9):.2f}; "
            "centroid coordinates on a bound, median 40k-100k "
            f"{median_over(diag, lambda r: r['centroids_on_bounds'], 40_000, RUNG):.2f}"
        )
    gaps = {
        v: scores.get((v, "Hopper's"), float("nan")) - scores.get((v, "paper's"), float("nan"))
        for v in ("vanilla", "rainbow")
    }
    sticks = {v: yardstick(v) for v in ("vanilla", "rainbow")}
    print(
        f"rung gap, Hopper's minus the paper's: "
        f"rainbow {gaps['rainbow']:.1f} (yardstick {sticks['rainbow']:.1f}), "
        f"vanilla {gaps['vanilla']:.1f} (yardstick {sticks['vanilla']:.1f})"
    )
    if gaps["rainbow"] > sticks["rainbow"] and gaps["vanilla"] >= -sticks["vanilla"]:
        verdict = "Hopper's rates"
    elif gaps["rainbow"] < -sticks["rainbow"]:
        verdict = "the paper's rates (no change)"
    elif any(g != g for g in gaps.values()):
        verdict = "not yet: a trial has not reached the rung"
    else:
        verdict = "undecided on one seed (no change; seed 1 next)"
    print(f"the rule's verdict: {verdict}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent / "runs")
