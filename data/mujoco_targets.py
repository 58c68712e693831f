"""Issue 11's targets, counted from the run files in data/: python data/mujoco_targets.py

Hopper-v5: a run passes if its final (100 greedy episodes) is above 2500 and its last evaluation is at least
80% of its best. HalfCheetah-v5: a group's mean final within SB3 SAC's 95% interval, or above. Prints, per
group of the README's summary table ("MuJoCo at cpu scale"), the finals seed by seed and the count or the
mean.
"""

import csv
import json
from pathlib import Path

from rbf_tutorial.stats import mean_interval

DATA = Path(__file__).parent
HOPPER = {
    "rainbow, float32": [
        "hopper_cpu_confirm_rainbow_float32/runs/*",
        "hopper_cpu_confirm_rainbow_float32_more/runs/*",
    ],
    "rainbow, bf16": ["hopper_cpu_confirm_rainbow/runs/*"],
    "vanilla, float32": [
        "hopper_cpu_confirm_vanilla_float32/runs/*",
        "hopper_cpu_vanilla_layernorm/runs/*value_layer_norm=false_seed*",
    ],
    "vanilla, bf16": [
        "hopper_cpu_search/runs/Hopper-v5_vanilla_cpu_lr=0.0003_lr_location=3e-05_seed0",
        "hopper_cpu_confirm_vanilla/runs/*",
    ],
    "SB3 SAC": ["sac_hopper_cpu/runs/*", "sac_hopper_cpu_more/runs/*"],
}
HALFCHEETAH = {
    "rainbow, the preset": [
        "halfcheetah_cpu_rates/runs/HalfCheetah-v5_rainbow_cpu_seed0",
        "halfcheetah_cpu_preset/runs/*",
    ],
    "rainbow, Hopper's rates": ["halfcheetah_cpu_confirm_rainbow/runs/*"],
    "vanilla, Hopper's rates": ["halfcheetah_cpu_confirm_vanilla/runs/*"],
    "SB3 SAC": ["sac_halfcheetah_cpu/runs/*"],
}


def finished(patterns: list[str]) -> list[tuple[float, list[float]]]:
    """(final mean return, evaluation mean returns) of every finished run the patterns match, by seed."""
    out = []
    for pattern in patterns:
        for root in sorted(DATA.glob(pattern)):
            final = root / "final_evaluation.json"
            if final.is_file():
                with open(root / "evaluations.csv") as f:
                    returns = [float(row["mean_return"]) for row in csv.DictReader(f)]
                seed = json.loads((root / "run.json").read_text())["seed"]
                out.append((seed, json.loads(final.read_text())["final_mean_return"], returns))
    return [(final, returns) for _, final, returns in sorted(out, key=lambda run: run[0])]


for name, patterns in HOPPER.items():
    runs = finished(patterns)
    passed = sum(final > 2500 and returns[-1] >= 0.8 * max(returns) for final, returns in runs)
    finals = ", ".join(f"{final:.1f}" for final, _ in runs)
    print(f"Hopper-v5 {name}: {passed} of {len(runs)} pass ({finals})")
sac = mean_interval([final for final, _ in finished(HALFCHEETAH["SB3 SAC"])])
for name, patterns in HALFCHEETAH.items():
    if name == "SB3 SAC":
        print(f"HalfCheetah-v5 SB3 SAC: mean {sac}")
        continue
    finals = [final for final, _ in finished(patterns)]
    mean = mean_interval(finals)
    verdict = "within or above" if mean.value >= sac.low else "below"
    print(
        f"HalfCheetah-v5 {name}: mean {mean} ({', '.join(f'{f:.1f}' for f in finals)}): {verdict} SAC's {sac}"
    )
