"""Config: validation messages, variant naming, serialisation and the migration of old dicts."""

import dataclasses
import json
import math

import pytest

from rbf_tutorial import Config, ConfigError, preset
from rbf_tutorial.config import SCALES
from rbf_tutorial.variants import SWITCHES, VARIANTS, variant_name, variant_switches

POSITIVE_INT = "a positive integer"
POSITIVE_NUMBER = "a positive number"
UNIT = "a number in [0, 1]"

# (field, bad value, what the message must say is accepted)
BAD_VALUES = [
    ("total_steps", 0, POSITIVE_INT),
    ("total_steps", -5, POSITIVE_INT),
    ("total_steps", True, POSITIVE_INT),  # a bool is not a count
    ("total_steps", 2.5, POSITIVE_INT),
    ("total_steps", "100", POSITIVE_INT),
    ("n_centroids", 0, POSITIVE_INT),
    ("batch_size", True, POSITIVE_INT),
    ("buffer_size", 0, POSITIVE_INT),
    ("updates_per_step", 0, POSITIVE_INT),
    ("steps_per_episode", True, POSITIVE_INT),
    ("n_quantiles", 0, POSITIVE_INT),
    ("n_step", 0, POSITIVE_INT),
    ("eval_every", 0, POSITIVE_INT),
    ("eval_episodes", True, POSITIVE_INT),
    ("checkpoint_every", -1, POSITIVE_INT),
    ("beta", 0.0, POSITIVE_NUMBER),
    ("lr", -1e-3, POSITIVE_NUMBER),
    ("lr_location", 0, POSITIVE_NUMBER),
    ("reward_clip", math.nan, POSITIVE_NUMBER),
    ("epsilon_exponent", 0, POSITIVE_NUMBER),
    ("kappa", -1.0, POSITIVE_NUMBER),
    ("noisy_sigma0", 0.0, POSITIVE_NUMBER),
    ("gamma", 1.5, UNIT),
    ("gamma", -0.1, UNIT),
    ("tau", 0.0, "a number in (0, 1]"),
    ("tau", 1.5, "a number in (0, 1]"),
    ("location_dropout", 1.0, "a probability in [0, 1)"),
    ("location_dropout", -0.1, "a probability in [0, 1)"),
    ("per_alpha", 1.1, UNIT),
    ("per_beta_start", -0.1, UNIT),
    ("per_beta_end", 2.0, UNIT),
    ("per_eps", 0.0, POSITIVE_NUMBER),
    ("gaussian_sigma", -0.1, "a non-negative number"),
    ("grad_clip", 0.0, "None or a positive number"),
    ("grad_clip", -1.0, "None or a positive number"),
    ("value_hidden", (), "a non-empty tuple of positive widths"),
    ("value_hidden", (32, 0), "a non-empty tuple of positive widths"),
    ("location_hidden", (-1,), "a non-empty tuple of positive widths"),
    ("dueling_operator", "min", "one of ('max', 'mean', 'base_offset')"),
    ("td_loss", "l1", "one of ('mse', 'huber')"),
    ("quantile_reduction", "median", "one of ('sum', 'mean')"),
    ("exploration", "boltzmann", "one of ('epsilon', 'gaussian', 'none')"),
    ("learning_starts", -1, "a non-negative integer"),
    ("task", "", "a Gymnasium environment id"),
    ("kernel_block_elements", 0, "None or a positive integer"),
    ("kernel_block_elements", -1, "None or a positive integer"),
    ("kernel_block_elements", 2.5, "None or a positive integer"),
    ("kernel_block_elements", "1024", "None or a positive integer"),
    ("scale", "huge", "one of ('paper', 'cpu', 'quick', 'custom')"),
    ("scale", "Paper", "one of ('paper', 'cpu', 'quick', 'custom')"),
    ("variant", 5, "a variant name, or '' to name the switches"),
    ("value_layer_norm", "yes", "True or False"),
    ("value_layer_norm", 1, "True or False"),
]


@pytest.mark.parametrize("field,value,accepted", BAD_VALUES)
def test_every_validation_error_names_the_field_and_what_is_accepted(field, value, accepted):
    with pytest.raises(ConfigError) as info:
        Config(**{field: value})
    message = str(info.value)
    assert message.startswith(f"Config.{field}=") and f"expected {accepted}" in message, message
    assert isinstance(info.value, ValueError)  # `except ValueError` keeps working


def test_batch_size_above_buffer_size_names_both():
    with pytest.raises(ConfigError, match=r"Config\.batch_size=1000 .*at most buffer_size=100"):
        Config(batch_size=1000, buffer_size=100)


def test_unknown_variant_names_the_token_and_the_known_variants():
    with pytest.raises(ConfigError) as info:
        Config(variant="dist_magic")
    message = str(info.value)
    assert "unknown variant 'dist_magic'" in message and "'magic' is not a component" in message
    assert all(name in message for name in VARIANTS)


# Values of the wrong type: each a ConfigError naming the field (they once passed or raised TypeError).
WRONG_TYPES = [
    pytest.param(
        "kernel_block_elements",
        True,
        "None or a positive integer",
    ),
    pytest.param(
        "learning_starts",
        2.5,
        "a non-negative integer",
    ),
    pytest.param(
        "learning_starts",
        True,
        "a non-negative integer",
    ),
    pytest.param(
        "gamma",
        "high",
        UNIT,
    ),
    pytest.param(
        "location_dropout",
        None,
        "a probability in [0, 1)",
    ),
    pytest.param(
        "grad_clip",
        "0.1",
        "None or a positive number",
    ),
    pytest.param(
        "value_hidden",
        256,
        "a non-empty tuple of positive widths",
    ),
]


@pytest.mark.parametrize("field,value,accepted", WRONG_TYPES)
def test_values_of_the_wrong_type_are_a_config_error_naming_the_field(field, value, accepted):
    with pytest.raises(ConfigError) as info:
        Config(**{field: value})
    assert str(info.value).startswith(f"Config.{field}=") and accepted in str(info.value)


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_named_variant_is_its_own_canonical_name(variant):
    switches = variant_switches(variant)
    assert set(switches) == set(SWITCHES)
    assert variant_name(switches) == variant
    assert Config(**switches).variant == variant  # '' is named from the switches
    assert Config(variant=variant, **switches).variant == variant


def test_variant_names_from_switches():
    assert Config().variant == "vanilla"
    assert Config(distributional=True, double=True, per=True).variant == "rainbow"
    assert Config(distributional=True).variant == "distributional"
    assert Config(n_step=5).variant == "nstep"
    assert Config(noisy=True, dueling=True, n_step=3).variant == "dueling_noisy_nstep"
    assert (
        Config(per=True, double=True, distributional=True, dueling=True).variant == "dist_double_dueling_per"
    )
    # aliases and other token orders give the canonical name
    assert variant_name(variant_switches("dist")) == "distributional"
    assert variant_name(variant_switches("per_double")) == "double_per"
    assert variant_switches("rainbow") == dict(
        double=True, dueling=False, per=True, distributional=True, noisy=False, n_step=1
    )
    assert variant_switches("nstep")["n_step"] == 3


@pytest.mark.parametrize(
    "given,switches,right",
    [
        ("rainbow", {}, "vanilla"),
        ("double", dict(double=True, dueling=True), "double_dueling"),
        ("vanilla", dict(n_step=3), "nstep"),
        ("dist_double", dict(distributional=True, double=True, per=True), "rainbow"),
    ],
)
def test_a_variant_that_does_not_match_the_switches_names_the_right_one(given, switches, right):
    with pytest.raises(ConfigError) as info:
        Config(variant=given, **switches)
    message = str(info.value)
    assert f"Config.variant={given!r} does not match" in message and f"variant={right!r}" in message, message


def test_nstep_means_any_n_above_one():
    assert Config(variant="nstep", n_step=5).n_step == 5
    with pytest.raises(ConfigError, match="variant='vanilla'"):
        Config(variant="nstep", n_step=1)


def test_dataclasses_replace_revalidates():
    rainbow = preset("Pendulum-v1", "rainbow", "cpu")
    with pytest.raises(ConfigError, match=r"Config\.lr=-1"):
        dataclasses.replace(rainbow, lr=-1.0)
    with pytest.raises(ConfigError, match="variant='dist_double'"):
        dataclasses.replace(rainbow, per=False)  # the name no longer matches
    renamed = dataclasses.replace(rainbow, per=False, variant="")
    assert renamed.variant == "dist_double" and renamed.scale == "cpu"
    assert dataclasses.replace(rainbow, lr=1e-3).variant == "rainbow"
    assert rainbow.lr == 2.5e-4  # the original is left alone


@pytest.mark.parametrize(
    "config",
    [
        preset("Pendulum-v1", "rainbow", "cpu"),
        preset("HalfCheetah-v5", "dist_double_dueling_per", "paper"),
        preset("Ant-v5", "noisy_nstep", "quick"),
        Config(
            kernel_block_elements=None,
            fused_adam=False,
            fast_dropout=False,
            grad_clip=0.1,
            extra={"why": "x"},
        ),
    ],
    ids=["pendulum-cpu", "halfcheetah-paper", "ant-quick", "custom"],
)
def test_to_dict_to_json_from_dict_round_trip(config):
    data = config.to_dict()
    assert data["value_hidden"] == list(config.value_hidden) and isinstance(data["value_hidden"], list)
    assert data["variant"] == config.variant and data["scale"] == config.scale
    assert Config.from_dict(data) == config
    text = config.to_json()
    assert json.loads(text) == data and list(json.loads(text)) == sorted(data)
    again = Config.from_dict(json.loads(text))
    assert again == config and again.value_hidden == config.value_hidden


def test_from_dict_migrates_an_old_dict_with_variant_and_scale_in_extra():
    config = preset("Pendulum-v1", "rainbow", "cpu")
    old = config.to_dict()
    for name in ("variant", "scale", "fused_adam", "fast_dropout", "kernel_block_elements"):
        del old[name]
    old["extra"] = dict(old["extra"], variant="rainbow", scale="cpu")
    migrated = Config.from_dict(old)
    assert migrated.variant == "rainbow" and migrated.scale == "cpu"
    assert "variant" not in migrated.extra and "scale" not in migrated.extra
    assert migrated.extra == config.extra
    assert migrated.fused_adam is True and migrated.fast_dropout is True
    assert migrated.kernel_block_elements == Config().kernel_block_elements
    assert migrated == config
    assert old["extra"]["variant"] == "rainbow"  # the caller's dict is not changed


def test_from_dict_loads_a_config_from_before_matmul_precision_as_float32():
    """Runs and checkpoints made before the field existed computed in float32; a config that
    names its precision keeps it, and a new Config defaults to 'auto'."""
    config = preset("Pendulum-v1", "vanilla", "cpu")
    assert config.matmul_precision == "auto"
    old = config.to_dict()
    del old["matmul_precision"], old["compile"]
    migrated = Config.from_dict(old)
    assert migrated.matmul_precision == "float32" and migrated.compile is False
    assert Config.from_dict(config.to_dict()).matmul_precision == "auto"


def test_from_dict_of_a_dict_without_variant_or_scale():
    old = preset("Pendulum-v1", "dist_double", "quick").to_dict()
    del old["variant"], old["scale"]
    migrated = Config.from_dict(old)
    assert migrated.scale == "custom" and migrated.variant == "dist_double"
    assert "custom" not in SCALES  # not a preset scale, only a Config's


def test_from_dict_rejects_unknown_keys_naming_them():
    data = Config().to_dict()
    data["centroids"], data["lr_value"] = 5, 1e-3
    with pytest.raises(ConfigError, match=r"unknown Config fields \['centroids', 'lr_value'\]; accepted"):
        Config.from_dict(data)


def test_from_dict_of_an_old_dict_whose_variant_does_not_match():
    old = Config(double=True).to_dict()
    del old["variant"]
    old["extra"] = {"variant": "rainbow"}
    with pytest.raises(ConfigError, match="variant='double'"):
        Config.from_dict(old)
