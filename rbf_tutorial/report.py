"""The report of a sweep (or of any folder of run directories): the tables and figures a paper prints.

    python -m rbf_tutorial report SWEEP_DIR [--threshold -200] [--compare rainbow vanilla]

Per (task, variant, overrides), over the seeds: the final return (each run's final greedy
evaluation) as an interquartile mean with a bootstrap 95% interval and as a mean with a Student-t
95% interval; with a threshold, how many seeds reached it and the median steps and training seconds
(evaluations excluded) of the first evaluation at or above it; with two variants to compare,
P(A > B) per task and over tasks, with a stratified bootstrap interval. Writes SWEEP_DIR/report/:
summary.csv, summary.md, comparison.csv (with --compare), and curves_TASK.png (mean and 95% band
against environment steps and against training seconds). For a successive-halving search (a
halving.csv in the folder) summary.md also gives each candidate's score at each rung, and
halving_TASK.png draws every candidate's evaluations (mean over its seeds), the stopped ones
included. Runs without a final evaluation (running, killed, failed) are listed apart with their last
evaluation and left out of every statistic; a folder with none finished yet still gets that list.
"""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

import numpy as np

from .errors import RunDirectoryError
from .plotting import plot_learning_curves
from .run_dir import Run, read_csv, read_json, read_run, read_text_csv, steps_to_threshold, write_csv
from .stats import mean_interval, probability_of_improvement_interval, stratified_interval

SUMMARY_FIELDS = [
    "task",
    "variant",
    "overrides",
    "seeds",
    "final_iqm",
    "iqm_low",
    "iqm_high",
    "final_mean",
    "mean_low",
    "mean_high",
    "train_seconds",
]
THRESHOLD_FIELDS = ["reached", "median_steps_to_threshold", "median_seconds_to_threshold"]


def find_runs(folder: str | os.PathLike) -> list[tuple[Run, str]]:
    """(run, overrides label) for every finished run directory in folder (a sweep's runs/ or the
    folder itself)."""
    runs = [(run, label) for run, label, _ in _all_runs(folder) if run.final is not None]
    if not runs:
        raise RunDirectoryError(f"no finished run directories (with final_evaluation.json) under {folder}")
    return runs


def _all_runs(folder: str | os.PathLike) -> list[tuple[Run, str, str | None]]:
    """(run, overrides label, trials.csv status or None) for every run directory in folder, finished
    or not."""
    folder = Path(folder)
    root = folder / "runs" if (folder / "runs").is_dir() else folder
    trials = {row["name"]: row for row in read_text_csv(folder / "trials.csv")}
    runs = []
    for config in sorted(root.glob("*/config.json")):
        trial = trials.get(config.parent.name, {})
        runs.append((read_run(config.parent), trial.get("overrides", "{}"), trial.get("status")))
    return runs


def _train_seconds(row: dict) -> float:
    # runs logged before evaluations were timed apart have wall seconds only
    return row.get("train_seconds", row["wall_seconds"])


def build_report(
    folder: str | os.PathLike,
    threshold: float | None = None,
    compare: list[str] | None = None,
    n_resamples: int = 2000,
) -> dict:
    """Compute the report of folder and write it to folder/report/; returns its tables and paths."""
    folder = Path(folder)
    grid = (read_json(folder / "sweep.json") or {}).get("grid", {})
    threshold = grid.get("threshold") if threshold is None else threshold
    compare = grid.get("compare") if compare is None else compare
    every = _all_runs(folder)
    if not every:
        raise RunDirectoryError(f"no run directories (with config.json) under {folder}")
    groups: dict[tuple, list[Run]] = defaultdict(list)
    for run, label, _ in every:
        if run.final is not None:
            groups[(run.config.task, run.config.variant, label)].append(run)
    unfinished = [
        (run, label, status or "unfinished")
        for run, label, status in every
        if run.final is None and status != "stopped"  # stopped: the halving table
    ]

    rows = []
    for (task, variant, label), runs in groups.items():
        finals = [r.final["final_mean_return"] for r in runs]
        iqm = stratified_interval(finals, n_resamples=n_resamples)
        mean = mean_interval(finals)
        row = {
            "task": task,
            "variant": variant,
            "overrides": label,
            "seeds": len(runs),
            "final_iqm": iqm.value,
            "iqm_low": iqm.low,
            "iqm_high": iqm.high,
            "final_mean": mean.value,
            "mean_low": mean.low,
            "mean_high": mean.high,
            # training time, evaluations excluded: the last evaluation row is the end of training
            "train_seconds": float(np.mean([_train_seconds(r.evaluations[-1]) for r in runs])),
        }
        if threshold is not None:
            crossings = np.array(
                [steps_to_threshold(r.evaluations, threshold, "train_seconds") for r in runs]
            )
            reached = ~np.isnan(crossings[:, 0])
            row["reached"] = f"{int(reached.sum())}/{len(runs)}"
            row["median_steps_to_threshold"] = (
                float(np.median(crossings[reached, 0])) if reached.any() else ""
            )
            row["median_seconds_to_threshold"] = (
                float(np.median(crossings[reached, 1])) if reached.any() else ""
            )
        rows.append(row)

    out = folder / "report"
    out.mkdir(exist_ok=True)
    fields = SUMMARY_FIELDS + (THRESHOLD_FIELDS if threshold is not None else [])
    write_csv(out / "summary.csv", fields, rows)
    comparison = _compare(groups, compare, n_resamples) if compare and groups else []
    if comparison:
        write_csv(out / "comparison.csv", list(comparison[0]), comparison)
    figures = [_curves(task, groups, out, threshold) for task in dict.fromkeys(k[0] for k in groups)]
    text = _markdown(folder, rows, comparison, threshold, compare, figures)
    if unfinished:
        text += "\n" + _unfinished_markdown(unfinished)
    halving = read_text_csv(folder / "halving.csv")
    if halving:
        text += "\n" + _halving_markdown(halving, _halving_figures(folder, halving, out))
    (out / "summary.md").write_text(text)
    return {
        "rows": rows,
        "comparison": comparison,
        "folder": out,
        "figures": figures,
        "unfinished": [run.root.name for run, _, _ in unfinished],
    }


def _compare(groups: dict, compare: list[str], n_resamples: int) -> list[dict]:
    a_name, b_name = compare
    by_task: dict[str, dict[str, list[float]]] = defaultdict(dict)
    for (task, variant, label), runs in groups.items():
        if variant in compare and label == "{}":
            by_task[task][variant] = [r.final["final_mean_return"] for r in runs]
    tasks = [t for t, v in by_task.items() if a_name in v and b_name in v]
    if not tasks:  # a sweep still running: the summary says so (_markdown)
        return []
    rows = []
    for task in [*tasks, "all tasks"]:
        chosen = tasks if task == "all tasks" else [task]
        poi = probability_of_improvement_interval(
            {t: by_task[t][a_name] for t in chosen},
            {t: by_task[t][b_name] for t in chosen},
            n_resamples=n_resamples,
        )
        rows.append(
            {
                "task": task,
                "a": a_name,
                "b": b_name,
                "p_a_beats_b": poi.value,
                "low": poi.low,
                "high": poi.high,
            }
        )
    return rows


def _interpolated(runs: list[Run], key: str, points: int = 60) -> list[np.ndarray]:
    """Each run's (x, return) curve on a common x grid: steps as evaluated, or seconds interpolated."""
    if key == "step":
        return [run.curve for run in runs]
    curves = [np.array([[_train_seconds(r), r["mean_return"]] for r in run.evaluations]) for run in runs]
    start = max(c[0, 0] for c in curves)
    end = min(c[-1, 0] for c in curves)
    grid = np.linspace(start, end, points) if end > start else np.array([end])
    return [np.stack([grid, np.interp(grid, c[:, 0], c[:, 1])], axis=1) for c in curves]


def _curves(task: str, groups: dict, out: Path, threshold: float | None) -> Path:
    from matplotlib.figure import Figure  # no pyplot: leaves a notebook's backend alone

    fig = Figure(figsize=(12, 4.2))
    axes = fig.subplots(1, 2)
    for ax, key, xlabel in zip(axes, ("step", "train_seconds"), ("environment steps", "training seconds")):
        curves = {
            f"{variant}{'' if label == '{}' else ' ' + label}": _interpolated(runs, key)
            for (t, variant, label), runs in groups.items()
            if t == task
        }
        plot_learning_curves(curves, title=f"{task}: against {xlabel}", ax=ax, threshold=threshold)
        ax.set_xlabel(xlabel)
    fig.tight_layout()
    path = out / f"curves_{task}.png"
    fig.savefig(path, dpi=110)
    return path


def _markdown(folder, rows, comparison, threshold, compare, figures) -> str:
    lines = [f"# Report of {folder.name}", ""]
    if not rows:
        return "\n".join(lines + ["No run has finished yet: no final returns to report.", ""])
    lines.append(
        "Final return: each seed's final greedy evaluation; interquartile mean (IQM) with a bootstrap "
        "95% interval, and mean with a Student-t 95% interval."
        + (
            f" Threshold {threshold:g}: seeds that reached it, median steps and training seconds."
            if threshold is not None
            else ""
        )
    )
    lines.append("")
    head = ["task", "variant", "overrides", "seeds", "final IQM [95% CI]", "mean [95% CI]", "train s"]
    if threshold is not None:
        head += [f"reached {threshold:g}", "median steps", "median train s"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [
            r["task"],
            r["variant"],
            "" if r["overrides"] == "{}" else r["overrides"],
            str(r["seeds"]),
            f"{r['final_iqm']:.1f} [{r['iqm_low']:.1f}, {r['iqm_high']:.1f}]",
            f"{r['final_mean']:.1f} [{r['mean_low']:.1f}, {r['mean_high']:.1f}]",
            f"{r['train_seconds']:.0f}",
        ]
        if threshold is not None:
            cells += [
                r["reached"],
                _num(r["median_steps_to_threshold"]),
                _num(r["median_seconds_to_threshold"]),
            ]
        lines.append("| " + " | ".join(cells) + " |")
    if compare and not comparison:
        lines += ["", f"No task has finished runs of both {compare[0]} and {compare[1]} yet: no comparison."]
    if comparison:
        a, b = compare
        lines += [
            "",
            f"Probability that a run of {a} beats a run of {b} (final return), with a stratified "
            "bootstrap 95% interval:",
            "",
        ]
        lines += ["| task | P(" + a + " > " + b + ") [95% CI] |", "|---|---|"]
        lines += [
            f"| {c['task']} | {c['p_a_beats_b']:.2f} [{c['low']:.2f}, {c['high']:.2f}] |" for c in comparison
        ]
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figures] + [""]
    return "\n".join(lines)


def _unfinished_markdown(unfinished: list[tuple[Run, str, str]]) -> str:
    lines = [
        "## Unfinished runs",
        "",
        "Not in the statistics above: runs without a final evaluation (still running, killed, or "
        "failed; trials.csv's status where the folder is a sweep), with their last evaluation.",
        "",
        "| run | status | last evaluated step | its mean return |",
        "|---|---|---|---|",
    ]
    for run, _, state in unfinished:
        last = run.evaluations[-1] if run.evaluations else None
        cells = [
            run.root.name,
            state,
            f"{last['step']:.0f}" if last else "-",
            f"{last['mean_return']:.1f}" if last else "-",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines + [""])


def _halving_markdown(table: list[dict], figures: list[Path]) -> str:
    rungs = [k for k in table[0] if k.startswith("score_at_")]
    lines = [
        "## Successive halving",
        "",
        "Score at a rung: the mean evaluation return over the second half of the steps up to it, "
        "averaged over seeds; the best candidates go on (halving.csv).",
        "",
    ]
    head = ["task", "variant", "overrides", "seeds"] + [f"score at {k[9:]}" for k in rungs] + ["stopped at"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in table:
        overrides = "" if row["overrides"] == "{}" else row["overrides"]
        cells = [row["task"], row["variant"], overrides, row["seeds"]]
        cells += [row[k] for k in rungs] + [row["stopped_at"] or "-"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figures] + [""]
    return "\n".join(lines)


def _halving_figures(folder: Path, table: list[dict], out: Path) -> list[Path]:
    from matplotlib.figure import Figure

    paths = []
    for task in dict.fromkeys(row["task"] for row in table):
        fig = Figure(figsize=(9, 5))
        ax = fig.subplots()
        for label, (steps, returns, stopped) in candidate_curves(folder, task).items():
            ax.plot(steps, returns, ":" if stopped else "-", label=label)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("mean greedy return (mean over seeds)")
        ax.set_title(f"{task}: every candidate (dotted: stopped at a rung)")
        ax.legend(fontsize=6)
        fig.tight_layout()
        paths.append(out / f"halving_{task}.png")
        fig.savefig(paths[-1], dpi=110)
    return paths


def candidate_curves(folder: str | os.PathLike, task: str) -> dict[str, tuple[np.ndarray, np.ndarray, bool]]:
    """Each candidate of a sweep's task (variant and overrides, its seeds together): label ->
    (steps, mean evaluation return over its seeds at the steps all of them reached, stopped at a
    rung or not)."""
    folder = Path(folder)
    candidates: dict[tuple, list[dict]] = defaultdict(list)
    for trial in read_text_csv(folder / "trials.csv"):
        if trial["task"] == task:
            candidates[(trial["variant"], trial["overrides"])].append(trial)
    curves = {}
    for (variant, overrides), group in sorted(candidates.items()):
        rows = [read_csv(folder / "runs" / t["name"] / "evaluations.csv") for t in group]
        rows = [r for r in rows if r]
        if not rows:
            continue
        k = min(len(r) for r in rows)  # the evaluations every seed reached (one grid of steps)
        label = f"{variant} {'' if overrides == '{}' else overrides}".strip()
        curves[label] = (
            np.array([r["step"] for r in rows[0][:k]]),
            np.mean([[r["mean_return"] for r in seed[:k]] for seed in rows], axis=0),
            all(t["status"] == "stopped" for t in group),
        )
    return curves


def _num(value) -> str:
    return "" if value == "" else f"{value:.0f}"
