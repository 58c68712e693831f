"""Presets: every task x variant x scale builds a valid Config with the documented sizes (configs only,
no environments)."""

import dataclasses
import itertools

import pytest

from rbf_tutorial import Config, ConfigError, preset
from rbf_tutorial.config import SCALES
from rbf_tutorial.envs import TASKS
from rbf_tutorial.presets import (
    CPU_EXPLORATION,
    CPU_RATES,
    CPU_STEPS,
    EXPLORATION_NOTES,
    PAPER_TASKS,
    RATE_NOTES,
)
from rbf_tutorial.variants import SWITCHES, VARIANTS, variant_switches

DEFAULTS = Config()
# Fields a preset sets from the task, the variant or the scale; every other field keeps its default.
PER_TASK = {"task", "variant", "scale", "eval_every", "checkpoint_every", "extra", *SWITCHES}


def test_presets_cover_the_seven_tasks_at_three_scales():
    assert tuple(PAPER_TASKS) == TASKS and set(CPU_STEPS) == set(TASKS)
    assert SCALES == ("paper", "cpu", "quick")


@pytest.mark.parametrize("task,scale", list(itertools.product(TASKS, SCALES)))
def test_every_task_variant_and_scale_builds_a_matching_config(task, scale):
    for variant in VARIANTS:
        config = preset(task, variant, scale)
        assert isinstance(config, Config)
        config.validate()
        assert (config.task, config.variant, config.scale) == (task, variant, scale)
        assert {name: getattr(config, name) for name in SWITCHES} == variant_switches(variant)
        assert config.batch_size <= config.buffer_size
        assert Config.from_dict(config.to_dict()) == config


@pytest.mark.parametrize("task", TASKS)
def test_paper_scale_is_the_papers_table(task):
    config = preset(task, "vanilla", "paper")
    for name, value in PAPER_TASKS[task].items():
        assert getattr(config, name) == value, name
    for field in dataclasses.fields(Config):
        if field.name not in PER_TASK and field.name not in PAPER_TASKS[task]:
            assert getattr(config, field.name) == getattr(DEFAULTS, field.name), field.name
    spe = PAPER_TASKS[task]["steps_per_episode"]
    assert config.eval_every == 10 * spe and config.checkpoint_every == min(50 * spe, config.total_steps // 5)


@pytest.mark.parametrize("task", TASKS)
def test_cpu_scale_cuts_sizes_and_steps_and_keeps_the_paper_rates_but_measured_ones(task):
    paper, cpu = preset(task, "rainbow", "paper"), preset(task, "rainbow", "cpu")
    assert cpu.n_centroids == {100: 50, 500: 100}[paper.n_centroids]
    assert cpu.value_hidden == (256, 256) and cpu.location_hidden == (256,) and cpu.n_quantiles == 16
    assert cpu.batch_size == 128 < paper.batch_size == 256  # a measured choice (presets.CPU_NOTES)
    assert cpu.total_steps == CPU_STEPS[task]
    assert cpu.buffer_size == min(paper.buffer_size, CPU_STEPS[task]) <= cpu.total_steps
    rates = CPU_RATES.get(task, {})
    for name in ("lr", "lr_location"):
        assert getattr(cpu, name) == rates.get(name, getattr(paper, name)), name
    if rates:  # a measured replacement says where it was measured
        assert "data/" in cpu.extra["rates"] and cpu.lr != paper.lr
    elif task in RATE_NOTES:  # the paper's rates, kept by a measurement that says where it was made
        assert "data/" in cpu.extra["rates"] and "paper's" in cpu.extra["rates"]
    else:
        assert "rates" not in cpu.extra
    for name in (
        "beta",
        "reward_clip",
        "steps_per_episode",
        "gamma",
        "tau",
    ):
        assert getattr(cpu, name) == getattr(paper, name), name
    assert cpu.eval_every == 10 * cpu.steps_per_episode == paper.eval_every
    assert "sizes" in cpu.extra and "total_steps" in cpu.extra  # why the values were chosen


def test_cpu_rates_on_hopper_are_the_searched_ones():
    # data/hopper_cpu_confirm_rainbow/: the runs behind them were made with these values as overrides
    hopper = preset("Hopper-v5", "rainbow", "cpu")
    assert (hopper.lr, hopper.lr_location) == (3e-4, 3e-5)
    # PER's alpha stays the paper's: 0.6 traded seeds (data/hopper_cpu_confirm_rainbow_alpha06/)
    assert hopper.per_alpha == preset("Hopper-v5", "rainbow", "paper").per_alpha == 0.1
    assert preset("Hopper-v5", "rainbow", "paper").lr == preset("Hopper-v5", "rainbow", "quick").lr == 5e-5
    assert preset("Humanoid-v5", "rainbow", "cpu").lr == PAPER_TASKS["Humanoid-v5"]["lr"]
    # data/ant_humanoid_cpu_rates/: Ant's rates grid, rainbow, seed 0
    ant = preset("Ant-v5", "rainbow", "cpu")
    assert (ant.lr, ant.lr_location) == (3e-4, 3e-5)


@pytest.mark.parametrize("task", TASKS)
def test_exploration_is_epsilon_greedy_but_where_a_measurement_replaced_it(task):
    """The paper's scale explores as the paper does; cpu scale, and quick scale with it (a code path, not a
    size), take CPU_EXPLORATION's measured replacement, which says where it was measured."""
    assert preset(task, "rainbow", "paper").exploration == "epsilon"
    measured = CPU_EXPLORATION.get(task, {})
    assert set(measured) <= {"exploration", "gaussian_sigma"}
    assert (task in EXPLORATION_NOTES) == bool(measured)
    for scale in ("cpu", "quick"):
        config = preset(task, "rainbow", scale)
        assert config.exploration == measured.get("exploration", "epsilon"), scale
        assert config.gaussian_sigma == measured.get("gaussian_sigma", DEFAULTS.gaussian_sigma), scale
        if measured:
            assert "data/" in config.extra["exploration"], scale
        else:
            assert "exploration" not in config.extra, scale
    # data/ant_cpu_exploration/: Gaussian noise, sigma 0.25, against epsilon-greedy at the same rates
    assert CPU_EXPLORATION == {"Ant-v5": dict(exploration="gaussian", gaussian_sigma=0.25)}


def test_cpu_centroid_cuts_by_task():
    assert preset("Pendulum-v1", "vanilla", "cpu").n_centroids == 50
    assert preset("HalfCheetah-v5", "vanilla", "cpu").n_centroids == 100
    assert preset("Humanoid-v5", "vanilla", "cpu").n_centroids == 100
    assert preset("Ant-v5", "vanilla", "cpu").buffer_size == 250_000  # the paper's smaller Ant buffer
    assert preset("Pendulum-v1", "vanilla", "cpu").buffer_size == 10_000


@pytest.mark.parametrize("task", TASKS)
def test_quick_scale_runs_in_seconds(task):
    quick = preset(task, "rainbow", "quick")
    assert quick.total_steps == 400 and quick.eval_every == 200 and quick.checkpoint_every == 200
    assert quick.n_centroids == 8 and quick.value_hidden == (32,) and quick.batch_size == 32
    assert quick.learning_starts == 32 and quick.eval_episodes == 2
    assert quick.lr == PAPER_TASKS[task]["lr"] and quick.beta == PAPER_TASKS[task]["beta"]


def test_preset_variants_beyond_the_named_ones():
    config = preset("Hopper-v5", "dist_dueling_per_noisy_nstep", "cpu")
    assert config.variant == "dist_dueling_per_noisy_nstep"
    assert (config.distributional, config.dueling, config.per, config.noisy, config.n_step) == (
        True,
        True,
        True,
        True,
        3,
    )
    assert config.double is False


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(task="Nope-v0"), r"no preset for task 'Nope-v0'; presets exist for Pendulum-v1, "),
        (dict(variant="magic"), "unknown variant 'magic'"),
        (dict(scale="huge"), r"unknown scale 'huge'; expected one of \('paper', 'cpu', 'quick'\)"),
        (dict(scale="custom"), "unknown scale 'custom'"),  # a Config's scale, not a preset's
    ],
)
def test_bad_preset_arguments_are_named(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        preset(**kwargs)
