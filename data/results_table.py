"""The README's results table, made from the files in this folder: every cell names the file it comes from.

    python data/results_table.py          # prints the markdown table
    python data/results_table.py --write  # replaces the table in README.md with it

Rows per task: our agents and SB3 SAC at cpu scale (the 100-episode final evaluation of each finished
run, their mean over seeds with a Student-t 95% interval from 3 seeds on), the authors' recorded
RBF-DQN runs (mean of their last 10 evaluations, or of the 10 evaluations up to the episode that
matches our budget, averaged over their seeds) and the published 1M-step numbers. A planned row with
no finished run says so.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent
sys.path.insert(0, str(DATA.parent))
from rbf_tutorial.run_dir import read_csv, read_json, read_text_csv  # noqa: E402
from rbf_tutorial.stats import mean_interval  # noqa: E402

# (label, glob of run directories under data/)
OURS = {
    "Pendulum-v1": [
        ("RBF-DQN vanilla", "pendulum_cpu_ablations_sweep/runs/Pendulum-v1_vanilla_cpu_seed*"),
        ("Rainbow RBF-DQN", "pendulum_cpu_ablations_sweep/runs/Pendulum-v1_rainbow_cpu_seed*"),
        ("SB3 SAC", "sac_pendulum_cpu/runs/Pendulum-v1_sac_seed*"),
    ],
    "LunarLanderContinuous-v3": [
        # seed 0 of today's preset is the rates probe's run at these rates; seeds 1 and 2 are the sweep's
        ("RBF-DQN vanilla", "lunarlander_cpu_rates/runs/*_vanilla_cpu_lr=0.0003_lr_location=3e-05_seed0"),
        ("RBF-DQN vanilla", "lunarlander_cpu_sweep/runs/LunarLanderContinuous-v3_vanilla_cpu_seed*"),
        ("Rainbow RBF-DQN", "lunarlander_cpu_rates/runs/*_rainbow_cpu_lr=0.0003_lr_location=3e-05_seed0"),
        ("Rainbow RBF-DQN", "lunarlander_cpu_sweep/runs/LunarLanderContinuous-v3_rainbow_cpu_seed*"),
        ("SB3 SAC", "sac_lunarlander_cpu/runs/LunarLanderContinuous-v3_sac_seed*"),
    ],
    "BipedalWalker-v3": [
        # the rates grid's promoted trial: Hopper's rates, which the grid's rule put into the preset
        ("Rainbow RBF-DQN", "bipedalwalker_cpu_rates/runs/*_rainbow_cpu_lr=0.0003_lr_location=3e-05_seed0"),
        ("SB3 SAC", "sac_bipedalwalker_cpu/runs/BipedalWalker-v3_sac_seed*"),
    ],
    "Hopper-v5": [
        ("RBF-DQN vanilla", "hopper_cpu_search/runs/Hopper-v5_vanilla_cpu_lr=0.0003_lr_location=3e-05_seed0"),
        ("RBF-DQN vanilla", "hopper_cpu_confirm_vanilla/runs/*_seed*"),
        ("RBF-DQN vanilla, float32 products", "hopper_cpu_confirm_vanilla_float32/runs/*_seed*"),
        (
            "RBF-DQN vanilla, float32 products, seeds 0 to 2 again on an AVX2 host",
            "hopper_cpu_vanilla_layernorm/runs/*_value_layer_norm=false_seed*",
        ),
        (
            "RBF-DQN vanilla, float32 products, layer norm in the value module (AVX2 host)",
            "hopper_cpu_vanilla_layernorm/runs/*_value_layer_norm=true_seed*",
        ),
        ("Rainbow RBF-DQN", "hopper_cpu_confirm_rainbow/runs/*_seed*"),
        ("Rainbow RBF-DQN, float32 products", "hopper_cpu_confirm_rainbow_float32/runs/*_seed*"),
        ("Rainbow RBF-DQN, float32 products", "hopper_cpu_confirm_rainbow_float32_more/runs/*_seed*"),
        ("Rainbow RBF-DQN, runs above resumed from 200k to 300k", "hopper_cpu_extend_rainbow/runs/*_seed*"),
        (
            "Rainbow RBF-DQN, float32 runs above resumed from 200k to 300k",
            "hopper_cpu_extend_rainbow_float32/runs/*_seed*",
        ),
        (
            "Rainbow RBF-DQN, float32 products, layer norm in the value module",
            "hopper_cpu_layernorm/runs/*_seed*",
        ),
        ("SB3 SAC", "sac_hopper_cpu/runs/Hopper-v5_sac_seed*"),
        ("SB3 SAC, seeds 3 and 4 on the AVX2 host", "sac_hopper_cpu_more/runs/Hopper-v5_sac_seed*"),
    ],
    "HalfCheetah-v5": [
        # the preset keeps the paper's rates; its seed 0 is the rates grid's promoted rainbow trial
        (
            "Rainbow RBF-DQN, the preset (the paper's rates, lr 1e-4, lr_location 7.5e-5)",
            "halfcheetah_cpu_rates/runs/HalfCheetah-v5_rainbow_cpu_seed0",
        ),
        (
            "Rainbow RBF-DQN, the preset (the paper's rates, lr 1e-4, lr_location 7.5e-5)",
            "halfcheetah_cpu_preset/runs/*_seed*",
        ),
        # the transfer check: Hopper's rates, not HalfCheetah's preset
        (
            "RBF-DQN vanilla, Hopper's rates (lr 3e-4, lr_location 3e-5)",
            "halfcheetah_cpu_confirm_vanilla/runs/*_seed*",
        ),
        (
            "Rainbow RBF-DQN, Hopper's rates (lr 3e-4, lr_location 3e-5)",
            "halfcheetah_cpu_confirm_rainbow/runs/*_seed*",
        ),
        (
            "RBF-DQN vanilla, Hopper's rates, seed 0 again in float32 (the rates grid's promoted trial)",
            "halfcheetah_cpu_rates/runs/HalfCheetah-v5_vanilla_cpu_lr=0.0003_lr_location=3e-05_seed0",
        ),
        ("SB3 SAC", "sac_halfcheetah_cpu/runs/HalfCheetah-v5_sac_seed*"),
    ],
    "Ant-v5": [
        (
            "Rainbow RBF-DQN, Gaussian noise sigma 0.25 (the preset: its rates, Hopper's, and exploration)",
            "ant_cpu_exploration/runs/Ant-v5_rainbow_cpu_exploration=gaussian_*_seed0",
        ),
        (
            "Rainbow RBF-DQN, epsilon-greedy, the preset's rates (Hopper's)",
            "ant_humanoid_cpu_rates/runs/Ant-v5_rainbow_cpu_lr=0.0003_lr_location=3e-05_seed0",
        ),
        ("SB3 SAC", "sac_ant_cpu/runs/Ant-v5_sac_seed*"),
    ],
    "Humanoid-v5": [
        (
            "Rainbow RBF-DQN, epsilon-greedy, Hopper's rates (the preset keeps the paper's)",
            "ant_humanoid_cpu_rates/runs/Humanoid-v5_rainbow_cpu_lr=0.0003_lr_location=3e-05_seed0",
        ),
        (
            "Rainbow RBF-DQN, Gaussian noise sigma 0.075 (not the preset), the paper's rates (the preset's)",
            "humanoid_cpu_exploration/runs/Humanoid-v5_rainbow_cpu_exploration=gaussian_*_seed0",
        ),
        ("SB3 SAC", "sac_humanoid_cpu/runs/Humanoid-v5_sac_seed*"),
    ],
}
# the authors' recorded runs: their file prefix, and the episode that matches our budget where steps and
# episodes correspond (HalfCheetah's episodes always last 1000 steps)
AUTHORS = {
    "BipedalWalker-v3": ("BipedalWalker", None),
    "Hopper-v5": ("Hopper", None),
    "HalfCheetah-v5": ("HalfCheetah", 200),
    "Ant-v5": ("Ant", None),
}
PUBLISHED = DATA / "published" / "fujimoto2018_table1.csv"


def finished_runs(pattern: str) -> list[tuple[Path, dict]]:
    finals = [(root, read_json(root / "final_evaluation.json")) for root in sorted(DATA.glob(pattern))]
    return [(root, final) for root, final in finals if final is not None]


def fmt_interval(values: list[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.1f} (1 seed)"
    if len(values) == 2:  # a Student-t interval of 2 seeds (t = 12.7) says little: no interval
        return f"{np.mean(values):.1f} (2 seeds: no interval)"
    interval = mean_interval(values)
    return f"{interval.value:.1f} [{interval.low:.1f}, {interval.high:.1f}]"


def authors_rows(task: str) -> list[str]:
    prefix, matching_episode = AUTHORS[task]
    rows = []
    for variant, label in (("vanilla", "authors' RBF-DQN"), ("per", "authors' RBF-DQN + PER")):
        files = sorted((DATA / "authors_rbf_dqn").glob(f"{prefix}_{variant}_seed*.csv"))
        curves = [np.array([[r["episode"], r["eval_return"]] for r in read_csv(f)]) for f in files]
        source = f"`authors_rbf_dqn/{prefix}_{variant}_seed*.csv`"
        if matching_episode is not None:
            at = [c[(c[:, 0] <= matching_episode)][-10:, 1].mean() for c in curves]
            window = [c[(c[:, 0] <= matching_episode)][-10:, 0] for c in curves]
            first, last = int(min(w[0] for w in window)), int(max(w[-1] for w in window))
            budget = f"{matching_episode} episodes (= our steps)"
            value = f"{np.mean(at):.1f} (mean of their evaluations at episodes {first} to {last})"
            rows.append(f"| | {label} (paper sizes) | {budget} | {len(files)} | {value} | {source} |")
        last = [c[-10:, 1].mean() for c in curves]
        end = int(min(c[-1, 0] for c in curves))
        first = int(min(c[-10, 0] for c in curves))
        value = f"{np.mean(last):.1f} (mean of their last 10 evaluations, episodes {first} to {end})"
        rows.append(
            f"| | {label} (paper sizes) | {end} episodes (their budget) | {len(files)} | {value} | {source} |"
        )
    return rows


def published_rows(task: str) -> list[str]:
    name = task.split("-")[0]
    rows = []
    for r in read_text_csv(PUBLISHED):
        if r["task"] == name:
            spread = f" +- {float(r['std']):.1f}" if r["std"] else ""
            agent = f"{r['algorithm']} (Fujimoto et al. 2018)"
            budget = f"1M steps, Gym {r['environment_version']}"
            value = f"{float(r['max_average_return']):.1f}{spread} (max of the average curve)"
            rows.append(f"| | {agent} | {budget} | {r['trials']} | {value} | `published/{PUBLISHED.name}` |")
    return rows


def table() -> str:
    lines = [
        "| task | agent | budget | seeds | return: mean [95% CI] | file(s) in data/ |",
        "|---|---|---|---|---|---|",
    ]
    for task, entries in OURS.items():
        first = True
        merged: dict[str, list[tuple[Path, dict]]] = {}
        patterns: dict[str, list[str]] = {}
        for label, pattern in entries:
            merged.setdefault(label, []).extend(finished_runs(pattern))
            patterns.setdefault(label, []).append(f"`{pattern.split('/runs/')[0]}/`")
        for label, runs in merged.items():
            runs.sort(key=lambda run: int(run[0].name.rsplit("_seed", 1)[1]))  # seed order across folders
            cell = f"| {task if first else ''} | {label} | "
            first = False
            if not runs:
                lines.append(cell + "cpu scale | 0 | no finished run on this protocol yet | |")
                continue
            steps = sorted(
                {final.get("steps", final.get("total_steps")) for _, final in runs}
            )  # SAC: total_steps
            finals = [final["final_mean_return"] for _, final in runs]
            seeds = ", ".join(f"{f:.1f}" for f in finals)
            budget = f"cpu scale, {'/'.join(f'{s // 1000}k' for s in steps)} steps"
            files = ", ".join(dict.fromkeys(patterns[label]))
            lines.append(
                cell + f"{budget} | {len(runs)} | {fmt_interval(finals)}; per seed {seeds} | {files} |"
            )
        if task in AUTHORS:
            lines.extend(authors_rows(task))
        lines.extend(published_rows(task))
    return "\n".join(lines)


def write_readme(readme: Path = DATA.parent / "README.md") -> bool:
    """Replace the results table in README.md (the block of lines that starts with this table's header)
    with today's; returns whether the file changed."""
    text, today = readme.read_text(), table()
    header = today.split("\n", 1)[0]
    start = text.find(header + "\n")
    if start < 0:
        raise SystemExit(f"{readme}: no line {header!r} to replace; paste the table once by hand")
    end = start
    while end < len(text) and text.startswith("|", end):
        end = text.find("\n", end) + 1 or len(text)
    new = text[:start] + today + "\n" + text[end:]
    readme.write_text(new)
    return new != text


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        print("README.md updated" if write_readme() else "README.md already up to date")
    elif sys.argv[1:]:
        raise SystemExit(f"unknown arguments {sys.argv[1:]}: accepted are none (print) or --write")
    else:
        print(table())
