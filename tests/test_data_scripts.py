"""The scripts that data/ READMEs cite for their tables print the numbers those tables show."""

import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).parent.parent / "data"


def run(script: str, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, str(DATA / script), *args], capture_output=True, text=True, timeout=120, check=True
    )
    return done.stdout


@pytest.mark.parametrize(
    "folder, expected",
    [
        # (folder of runs, numbers its README's table prints for them)
        ("lunarlander_cpu_rates", ["final 266.0 +- 38.2", "final -50.4 +- 85.7", "31/50 evaluations >= 200"]),
        ("lunarlander_cpu_sweep", ["final 80.6 +- 107.8", "best 250 at 66000", "at 50k 63"]),
    ],
)
def test_lunarlander_table(folder, expected):
    out = run("lunarlander_cpu_rates/table.py", *map(str, sorted((DATA / folder / "runs").iterdir())))
    for text in expected:
        assert text in out, f"{text!r} not in the table script's output for {folder}:\n{out}"


def test_extend_table():
    out = run("hopper_cpu_extend_rainbow_float32/table.py")
    expected = ["seed 1: 200k 2149.8 +- 578.5; 300k 2927.6 +- 448.8", "best 1670 at 260000; last / best 0.86"]
    for text in expected:
        assert text in out, f"{text!r} not in:\n{out}"


def test_episode_lengths():
    runs = DATA / "hopper_cpu_confirm_rainbow_alpha06" / "runs"
    out = run("hopper_cpu_confirm_rainbow_alpha06/episode_lengths.py", *map(str, sorted(runs.iterdir())))
    assert out.count("Hopper-v5_") == len(list(runs.iterdir()))
    # seed 0 from 100k to 150k, counted from its episodes.csv and diagnostics.csv
    assert "100k-150k: epsilon 0.16, training episodes 315 steps (0 of 157 full), greedy 646" in out


def test_lunge_table_is_made_from_data():
    """data/hopper_cpu_lunge/README.md shows the script's output over today's Hopper runs; new runs in
    data/ change it, and then the README's table and numbers are to be made again."""
    out = run("hopper_cpu_lunge/lunge_exit.py")
    readme = (DATA / "hopper_cpu_lunge" / "README.md").read_text()
    block = readme.split("```\n", 1)[1].rsplit("```", 1)[0]
    assert block == out, (
        "data/hopper_cpu_lunge/README.md is out of date: paste `python data/hopper_cpu_lunge/lunge_exit.py`"
    )


def test_halfcheetah_rates_table_and_verdict():
    """The rung scores of data/halfcheetah_cpu_rates/README.md and the verdict of the grid's rule."""
    out = run("halfcheetah_cpu_rates/table.py")
    expected = [
        "rainbow paper's rates (lr 0.0001, lr_location 7.5e-05): rung score 1743.4",
        "rainbow Hopper's rates (lr 0.0003, lr_location 3e-05): rung score 1408.9",
        "vanilla paper's rates (lr 0.0001, lr_location 7.5e-05): rung score 669.7",
        "vanilla Hopper's rates (lr 0.0003, lr_location 3e-05): rung score 1476.1",
        "rainbow -334.5 (yardstick 282.2), vanilla 806.5 (yardstick 1428.0)",
        "the rule's verdict: the paper's rates (no change)",
    ]
    for text in expected:
        assert text in out, f"{text!r} not in:\n{out}"


def test_halfcheetah_posture():
    """data/halfcheetah_posture/: the shipped vanilla seed-2 agent runs on its back, the preset's seed 0
    upright (the share of steps upside down, robust to the products' arithmetic on another CPU)."""
    folder = DATA / "halfcheetah_posture"
    out = run(
        "halfcheetah_posture/posture.py",
        str(folder / "halfcheetah_vanilla_hopper_rates_seed2.pt"),
        str(DATA / "checkpoints" / "halfcheetah_rainbow_cpu_seed0.pt"),
        "--episodes",
        "1",
    )
    summaries = [line for line in out.splitlines() if "1 episodes:" in line]
    shares = [float(line.split("upside down ")[1].split()[0]) for line in summaries]
    assert len(shares) == 2, out
    assert shares[0] > 0.9 and shares[1] < 0.05, out


def test_mujoco_targets():
    """The pass counts and means of the README's summary table under "MuJoCo at cpu scale"."""
    out = run("mujoco_targets.py")
    expected = [
        "Hopper-v5 rainbow, float32: 3 of 5 pass",
        "Hopper-v5 rainbow, bf16: 2 of 3 pass",
        "Hopper-v5 vanilla, float32: 0 of 8 pass",
        "Hopper-v5 vanilla, bf16: 1 of 3 pass",
        "Hopper-v5 SB3 SAC: 1 of 4 pass",
        "HalfCheetah-v5 rainbow, the preset: mean 3012.1 [1294.4, 4729.8] (3757.3, 2887.7, 2391.3): below",
        "HalfCheetah-v5 rainbow, Hopper's rates: mean 2292.5 [571.4, 4013.6] (1756.4, 2046.4, 3074.8): below",
        "HalfCheetah-v5 vanilla, Hopper's rates: mean 2097.3 [-2389.3, 6584.0] "
        "(4165.9, 1293.1, 833.0): below",
        "HalfCheetah-v5 SB3 SAC: mean 5003.2 [3969.1, 6037.3]",
    ]
    for text in expected:
        assert text in out, f"{text!r} not in:\n{out}"


def test_rates_rule():
    """The rung scores of data/bipedalwalker_cpu_rates/README.md and the verdict of the grid's rule."""
    out = run("rates_rule.py", str(DATA / "bipedalwalker_cpu_rates"))
    expected = [
        "evaluations to 160k: -34, -54, -99, -42, -31, -110, -26, -39, -33, -103",
        "rung score -61.9;",
        "rung score 196.4; Q / MC median over 80k-160k 1.78;",
        "final 286.9 +- 79.5 (100 episodes at 300000)",
        "rule: b - a = 258.4 against 0.57 x max(|a|, |b|, 100) = 112.0: Hopper's rates",
    ]
    for text in expected:
        assert text in out, f"{text!r} not in:\n{out}"


def test_rates_rule_on_ant_and_humanoid():
    """The rung scores and verdicts of data/ant_humanoid_cpu_rates/README.md: Ant takes Hopper's rates,
    Humanoid keeps the paper's."""
    out = run("rates_rule.py", str(DATA / "ant_humanoid_cpu_rates"))
    ant, humanoid = out.split("Humanoid-v5 (rung at 100000)")
    for text in (
        "evaluations to 100k: -288, -329, -396, -266, -21, -563, -469, -949, -1163, -908",
        "rung score -810.3;",
        "rung score 809.4; Q / MC median over 50k-100k 1.22; last 388.4 at 200000; best 1016.0 at 140000",
        "final 457.3 +- 361.5 (100 episodes at 200000)",
        "rule: b - a = 1619.6 against 0.57 x max(|a|, |b|, 100) = 461.8: Hopper's rates",
    ):
        assert text in ant, f"{text!r} not in:\n{ant}"
    for text in (
        "rung score 257.0;",
        "rung score 326.8;",
        "rule: b - a = 69.8 against 0.57 x max(|a|, |b|, 100) = 186.3: the paper's rates",
    ):
        assert text in humanoid, f"{text!r} not in:\n{humanoid}"


def rates_rule():
    """data/rates_rule.py as a module, for the rule's yardstick its sibling rules borrow."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("rates_rule", DATA / "rates_rule.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ant_exploration_rule():
    """data/sweeps/ant_cpu_exploration.toml's rule on the shipped finals: the Gaussian run beats the epsilon
    one by more than the rule's margin, so Ant's cpu preset takes Gaussian noise; and the shipped Ant agent
    (that run's policy) walks: its 10 greedy episodes travel beyond the rule's 10 m on average (recorded:
    +56.94 m, data/ant_cpu_exploration/locomotion_final.txt)."""
    import json

    from rbf_tutorial import preset

    def final(folder: str, run: str) -> float:
        final_evaluation = DATA / folder / "runs" / run / "final_evaluation.json"
        return json.loads(final_evaluation.read_text())["final_mean_return"]

    e = final("ant_humanoid_cpu_rates", "Ant-v5_rainbow_cpu_lr=0.0003_lr_location=3e-05_seed0")
    g = final(
        "ant_cpu_exploration",
        "Ant-v5_rainbow_cpu_exploration=gaussian_gaussian_sigma=0.25_lr=0.0003_lr_location=3e-05_seed0",
    )
    assert (round(e, 1), round(g, 1)) == (457.3, 1471.4)
    margin = rates_rule().threshold(e, g)  # the rates grids' 0.57 x max(|e|, |g|, 100)
    assert g > 1000 and g - e > margin and round(margin, 1) == 838.7
    ant = preset("Ant-v5", "rainbow", "cpu")
    assert (ant.exploration, ant.gaussian_sigma) == ("gaussian", 0.25)
    out = run("locomotion.py", str(DATA / "checkpoints" / "ant_rainbow_cpu_seed0.pt"), "--episodes", "10")
    distance = float(out.splitlines()[-1].split("x distance ")[1].split(" m")[0])
    assert distance > 10, out  # the rule's bar, on the rule's 10 episodes
    recorded = (DATA / "ant_cpu_exploration" / "locomotion_final.txt").read_text().splitlines()[-1]
    assert "x distance +56.94 m" in recorded and "return 1615.0, length 873" in recorded


def test_locomotion_parts_add_up_to_the_return():
    """data/locomotion.py on the shipped Hopper agent: it hops forward, and the reward's parts it sums from
    `info` add up to the return it reports."""
    out = run("locomotion.py", str(DATA / "checkpoints" / "hopper_rainbow_cpu_seed0.pt"), "--episodes", "1")
    episode = out.splitlines()[0]
    total = float(episode.split("return ")[1].split(" ")[0])
    distance = float(episode.split("x distance ")[1].split(" m")[0])
    parts = episode.split("(")[1].rstrip(")").split(", ")
    values = {p.split()[0]: float(p.split()[1]) for p in parts}
    assert set(values) == {"forward", "ctrl", "survive"}, episode
    assert abs(sum(values.values()) - total) < 0.2, episode  # one decimal each
    # Hopper's forward reward is its x velocity, the distance over dt = 0.008 s summed over the episode: the
    # distance measured from the start position and the reward measure one thing (0.01 m rounding: 0.63)
    assert distance > 5 and abs(values["forward"] - distance / 0.008) < 1.5, episode
