"""Presets: the paper's seven tasks at three scales, for any variant (DESIGN.md §5, §7)."""

from __future__ import annotations

from .config import SCALES, Config
from .errors import ConfigError
from .variants import VARIANTS, variant_switches

__all__ = ["CPU_EXPLORATION", "CPU_RATES", "CPU_STEPS", "PAPER_TASKS", "SCALES", "VARIANTS", "preset"]

# The paper's appendix A.5 (DESIGN.md §5): steps, N, beta, lr, lr_location, reward clip, steps per episode.
PAPER_TASKS: dict[str, dict] = {
    "Pendulum-v1": dict(
        total_steps=40_000,
        n_centroids=100,
        beta=1.0,
        lr=2.5e-4,
        lr_location=2.5e-5,
        reward_clip=20.0,
        steps_per_episode=200,
    ),
    "LunarLanderContinuous-v3": dict(
        total_steps=200_000,
        n_centroids=100,
        beta=2.0,
        lr=2.5e-5,
        lr_location=1e-6,
        reward_clip=20.0,
        steps_per_episode=200,
    ),
    "BipedalWalker-v3": dict(
        total_steps=1_600_000,
        n_centroids=100,
        beta=2.0,
        lr=1e-5,
        lr_location=5e-6,
        reward_clip=20.0,
        steps_per_episode=1600,
    ),
    "Hopper-v5": dict(
        total_steps=1_000_000,
        n_centroids=100,
        beta=0.15,
        lr=5e-5,
        lr_location=1e-5,
        reward_clip=50.0,
        steps_per_episode=1000,
    ),
    "HalfCheetah-v5": dict(
        total_steps=2_000_000,
        n_centroids=500,
        beta=0.25,
        lr=1e-4,
        lr_location=7.5e-5,
        reward_clip=20.0,
        steps_per_episode=1000,
    ),
    "Ant-v5": dict(
        total_steps=2_000_000,
        n_centroids=100,
        beta=0.10,
        lr=1e-5,
        lr_location=5e-6,
        reward_clip=20.0,
        steps_per_episode=1000,
        buffer_size=250_000,
    ),
    "Humanoid-v5": dict(
        total_steps=2_000_000,
        n_centroids=500,
        beta=0.10,
        lr=1e-5,
        lr_location=5e-6,
        reward_clip=20.0,
        steps_per_episode=1000,
    ),
}

# cpu scale: a 2-core laptop. Sizes are cut where the update's FLOPs are (DESIGN.md §7); temperatures and
# clips stay the paper's, and so do the rates but where CPU_RATES says otherwise. The measurements behind
# them: data/pendulum_cpu/README.md.
CPU_STEPS = {
    "Pendulum-v1": 10_000,
    "LunarLanderContinuous-v3": 100_000,
    "BipedalWalker-v3": 300_000,
    "Hopper-v5": 300_000,
    "HalfCheetah-v5": 300_000,
    "Ant-v5": 300_000,
    "Humanoid-v5": 300_000,
}
# cpu scale's learning rates where measurements replaced the paper's (DESIGN.md 8.32, 8.33, 8.38, 8.39):
# the paper's rates are tuned for its 1M to 2M steps and its larger networks; within a cpu budget of 200k
# steps they leave Hopper standing still, within 100k LunarLander hovering and Ant paying for its actions
# without moving, and within 160k BipedalWalker not walking.
CPU_RATES: dict[str, dict] = {
    "LunarLanderContinuous-v3": dict(lr=3e-4, lr_location=3e-5),
    "BipedalWalker-v3": dict(lr=3e-4, lr_location=3e-5),
    "Hopper-v5": dict(lr=3e-4, lr_location=3e-5),
    "Ant-v5": dict(lr=3e-4, lr_location=3e-5),
}
# cpu scale's exploration where a measurement replaced epsilon-greedy (DESIGN.md 8.40; measured on rainbow,
# applied to every variant, as CPU_RATES are); quick scale takes it too, since it changes the code path, not
# a size. The paper's scale keeps the paper's epsilon-greedy.
CPU_EXPLORATION: dict[str, dict] = {
    "Ant-v5": dict(exploration="gaussian", gaussian_sigma=0.25),
}
EXPLORATION_NOTES = {
    "Ant-v5": "Gaussian action noise, sigma 0.25 (the authors' Ant value): seed 0, rainbow, Hopper's rates, "
    "200k steps, 100-episode final 1471.4 against 457.3 with epsilon-greedy (a gap of 1014.1, beyond the "
    "rule's 838.7), and it walks (10 greedy episodes of its final: +56.94 m on average), where the epsilon "
    "run moves but falls (data/ant_cpu_exploration/)",
}
CPU_SIZES = dict(value_hidden=(256, 256), location_hidden=(256,), n_quantiles=16, batch_size=128)
CPU_CENTROIDS = {100: 50, 500: 100}
# the Config fields each of a cpu preset's notes (its `extra`: sizes, rates, exploration) gives the reason
# for; an override that changes one of them drops the note (sweep.Trial.config). The total_steps note is
# about the presets' budgets and stays beside a run's own length.
NOTED_FIELDS = {
    "sizes": {*CPU_SIZES, "n_centroids"},
    "rates": {name for rates in CPU_RATES.values() for name in rates},
    "exploration": {name for exploration in CPU_EXPLORATION.values() for name in exploration},
}
CPU_NOTES = {
    "sizes": "value 2x256, location 1x256, N halved (100->50) or /5 (500->100): 1/5 to 1/10 of the "
    "paper's FLOPs per scalar update at batch 256 (DESIGN.md §7); Q=16 and batch 128 chosen by a "
    "5-seed search on Pendulum for the shortest training seconds to -200 "
    "(data/pendulum_cpu_sizes_sweep/, data/pendulum_cpu_batch_vanilla_sweep/)",
    "total_steps": "Pendulum: -200 reached by 6k to 8k steps in the first measured runs, so 10k; "
    "MuJoCo: 300k, a few hours here",
}
RATE_NOTES = {
    "LunarLanderContinuous-v3": "lr 3e-4, lr_location 3e-5 (Hopper's measured rates): at 100k steps, seed 0, "
    "vanilla 199.8 and rainbow 266.0 (100-episode finals), where the paper's lr 2.5e-5 / lr_location 1e-6 "
    "leave vanilla hovering at -50.4 (data/lunarlander_cpu_rates/); seeds 0 to 2: rainbow 242.0, every seed "
    "above 200, vanilla 158.5 (data/lunarlander_cpu_sweep/)",
    "BipedalWalker-v3": "lr 3e-4, lr_location 3e-5 (Hopper's measured rates): seed 0, rainbow, mean "
    "evaluation over 80k < step <= 160k 196.4 against -61.9 at the paper's lr 1e-5 / lr_location 5e-6 (a "
    "gap of 258.4, beyond the grid rule's 112.0); on to 300k it ends at 286.9 (100-episode final), where the "
    "paper's rates had not walked by 160k (data/bipedalwalker_cpu_rates/)",
    "Ant-v5": "lr 3e-4, lr_location 3e-5 (Hopper's measured rates): seed 0, rainbow, mean evaluation over "
    "50k < step <= 100k 809.4 against -810.3 at the paper's lr 1e-5 / lr_location 5e-6 (a gap of 1619.6, "
    "beyond the grid rule's 461.8; the paper's rates stay up but pay 2174 per episode in control costs); on "
    "to 200k it ends at 457.3 (100-episode final), moving forward but falling (data/ant_humanoid_cpu_rates/)",
    "Hopper-v5": "lr 3e-4 (SAC's rate), lr_location 3e-5: the leader of a successive-halving search over 15 "
    "candidates (data/hopper_cpu_search/); 200k steps, 100-episode finals: rainbow 2833, 2817, 1106 on "
    "seeds 0 to 2 (data/hopper_cpu_confirm_rainbow/), vanilla 2919, 1691, 975 "
    "(data/hopper_cpu_confirm_vanilla/), where the paper's lr 5e-5 / lr_location 1e-5 stand still "
    "(vanilla 1034, rainbow 471 after 150k: data/hopper_cpu_baseline/); in float32 products rainbow "
    "2764, 2150, 2935, 1211, 2882 on seeds 0 to 4, three of five above 2500 "
    "(data/hopper_cpu_confirm_rainbow_float32*/), vanilla none of five "
    "(data/hopper_cpu_confirm_vanilla_float32/)",
    # measured and kept: the paper's rates
    "HalfCheetah-v5": "the paper's lr 1e-4, lr_location 7.5e-5, kept after a measurement against Hopper's "
    "lr 3e-4 / lr_location 3e-5: seed 0, float32, mean evaluation over 60k to 100k steps, rainbow 1743.4 "
    "against 1408.9 (a gap beyond the rule's 282.2, the spread of two seeds of one config; the same run in "
    "bf16 scored 713.2, so not beyond noise), vanilla 669.7 against 1476.1 (a gap of 806.5, within its "
    "1428.0) (data/halfcheetah_cpu_rates/)",
}

# quick scale: seconds per run, for CI and for running every notebook cell top to bottom.
QUICK = dict(
    value_hidden=(32,),
    location_hidden=(32,),
    n_centroids=8,
    n_quantiles=8,
    batch_size=32,
    buffer_size=5_000,
    learning_starts=32,
    eval_episodes=2,
    checkpoint_every=200,
)
QUICK_STEPS = 400


def preset(task: str = "Pendulum-v1", variant: str = "rainbow", scale: str = "cpu") -> Config:
    """The Config of `variant` on `task` at `scale` ('paper', 'cpu' or 'quick')."""
    if task not in PAPER_TASKS:
        raise ConfigError(
            f"no preset for task {task!r}; presets exist for {', '.join(PAPER_TASKS)}. "
            "For another environment: dataclasses.replace(preset(...), task='YourEnv-v0')"
        )
    if scale not in SCALES:
        raise ConfigError(f"unknown scale {scale!r}; expected one of {SCALES}")
    values = dict(PAPER_TASKS[task])
    values.update(variant_switches(variant))
    spe = values["steps_per_episode"]
    values["eval_every"] = 10 * spe  # DESIGN.md §4
    extra = {}
    if scale == "cpu":
        values.update(CPU_SIZES)
        values["n_centroids"] = CPU_CENTROIDS[values["n_centroids"]]
        values["total_steps"] = CPU_STEPS[task]
        values["buffer_size"] = min(values.get("buffer_size", 500_000), CPU_STEPS[task])
        values.update(CPU_RATES.get(task, {}))
        extra.update(CPU_NOTES)
        if task in RATE_NOTES:
            extra["rates"] = RATE_NOTES[task]
    if scale != "paper":
        values.update(CPU_EXPLORATION.get(task, {}))
        if task in EXPLORATION_NOTES:
            extra["exploration"] = EXPLORATION_NOTES[task]
    if scale != "quick":
        # a short run checkpoints at least five times, so that a killed one loses at most a fifth;
        # long runs every 50 episodes (the replay buffer is written with each checkpoint)
        values["checkpoint_every"] = min(50 * spe, values["total_steps"] // 5)
    if scale == "quick":
        values.update(QUICK)
        values["total_steps"] = QUICK_STEPS
        values["eval_every"] = QUICK_STEPS // 2
    return Config(task=task, variant=variant, scale=scale, **values, extra=extra)
