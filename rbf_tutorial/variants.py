"""Variant names: which Rainbow components a name switches on ('vanilla', 'rainbow', 'dist_double', ...)."""

from __future__ import annotations

from .errors import ConfigError

SWITCHES = ("double", "dueling", "per", "distributional", "noisy", "n_step")
"""The Config fields a variant name sets."""

TOKENS = {
    "dist": "distributional",
    "distributional": "distributional",
    "double": "double",
    "per": "per",
    "dueling": "dueling",
    "noisy": "noisy",
    "nstep": "n_step",
}
"""Each token switches on one component; names join tokens with '_'."""

NSTEP = 3
"""The n of the 'nstep' token."""

RAINBOW = ("dist", "double", "per")
"""The paper's integrated agent: distributional + double + prioritized replay."""

VARIANTS = (
    "vanilla",
    "double",
    "per",
    "dueling",
    "distributional",
    "noisy",
    "nstep",
    "rainbow",
    "dist_double",
    "dist_per",
    "double_per",
    "double_dueling_per",
    "dist_double_dueling",
    "dist_double_dueling_per",
    "dist_dueling",
    "dueling_per",
)
"""Named variants (any other '_'-joined combination of TOKENS works too)."""

ORDER = ("dist", "double", "dueling", "per", "noisy", "nstep")
"""Token order in the names variant_name gives."""


def variant_switches(variant: str) -> dict:
    """The component switches of a variant name: {'double': bool, ..., 'n_step': int}."""
    if not isinstance(variant, str) or not variant:
        raise ConfigError(f"variant must be a name such as {VARIANTS}, got {variant!r}")
    switches = dict(double=False, dueling=False, per=False, distributional=False, noisy=False, n_step=1)
    if variant == "vanilla":
        return switches
    names = RAINBOW if variant == "rainbow" else variant.split("_")
    for name in names:
        if name not in TOKENS:
            raise ConfigError(
                f"unknown variant {variant!r}: {name!r} is not a component. Known variants: "
                f"{', '.join(VARIANTS)}; or join components {sorted(set(TOKENS))} with '_'"
            )
        field = TOKENS[name]
        switches[field] = NSTEP if field == "n_step" else True
    return switches


def variant_name(switches: dict) -> str:
    """The name of a set of switches: 'vanilla', 'rainbow', one component's name, or tokens joined
    by '_' in ORDER (variant_switches(variant_name(s)) == s, but for n_step's value)."""
    on = [
        token
        for token in ORDER
        if (switches[TOKENS[token]] > 1 if token == "nstep" else switches[TOKENS[token]])
    ]
    if not on:
        return "vanilla"
    if tuple(on) == tuple(sorted(RAINBOW, key=ORDER.index)):
        return "rainbow"
    if len(on) == 1:
        return {"dist": "distributional"}.get(on[0], on[0])
    return "_".join(on)
