"""Every hyperparameter of (Rainbow) RBF-DQN in one dataclass, validated on construction."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

from .errors import ConfigError
from .variants import SWITCHES, variant_name, variant_switches

CUSTOM = "custom"
"""The scale of a Config whose sizes were set by hand."""

SCALES = ("paper", "cpu", "quick")
"""Preset scales: the paper's sizes (a GPU's work), a 2-core laptop, and seconds for CI (DESIGN.md §7)."""

DUELING_OPERATORS = ("max", "mean", "base_offset")
TD_LOSSES = ("mse", "huber")
QUANTILE_REDUCTIONS = ("sum", "mean")
EXPLORATIONS = ("epsilon", "gaussian", "none")
EPSILON_COUNTS = ("steps", "episodes")
UPDATE_SCHEDULES = ("step", "episode")
BOOLEAN_FIELDS = (
    "double",
    "dueling",
    "per",
    "per_weights",
    "distributional",
    "noisy",
    "value_layer_norm",
    "fused_adam",
    "fast_dropout",
    "compile",
)
MATMUL_PRECISIONS = ("auto", "float32", "bf16")


@dataclass
class Config:
    """Hyperparameters of one RBF-DQN agent. Defaults are the paper's Pendulum-v1 values (DESIGN.md §5)."""

    task: str = "Pendulum-v1"
    """Gymnasium environment id (finite Box actions, flat Box observations)."""
    variant: str = ""
    """The name of the Rainbow components switched on ('vanilla', 'rainbow', 'dist_double', ...; see
    variants.py). It must match the switches below; '' (the default) names them."""
    scale: str = CUSTOM
    """The preset scale the sizes and budgets come from ('paper', 'cpu', 'quick'), or 'custom'."""
    total_steps: int = 40_000
    """Environment steps of a full training run."""

    # --- RBF Q-function (eq. 1, 2) ---
    n_centroids: int = 100
    """N, the number of centroids a_i(s)."""
    beta: float = 1.0
    """RBF temperature: larger is a sharper kernel, greedy error O(e^-beta)."""
    value_hidden: tuple[int, ...] = (512, 512, 512)
    """Hidden widths of the centroid value module v_i(s)."""
    location_hidden: tuple[int, ...] = (512,)
    """Hidden widths of the centroid location module a_i(s)."""
    location_dropout: float = 0.4
    """Dropout before the location module's ReLU (active only in updates, as the reference)."""

    # --- optimisation ---
    lr: float = 2.5e-4
    """Adam learning rate of the value side."""
    lr_location: float = 2.5e-5
    """Adam learning rate of the location side (the paper lists only the value-side rate)."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak rate of the target network after every update (the code ran 0.005, the table 0.05)."""
    batch_size: int = 256
    """Transitions per update."""
    buffer_size: int = 500_000
    """Replay capacity in transitions."""
    learning_starts: int = 256
    """Updates begin once the buffer holds this many transitions (at least one batch)."""
    updates_per_step: int = 1
    """Gradient updates per environment step (update_schedule 'step')."""
    update_schedule: str = "step"
    """'step': updates_per_step updates after every environment step (the paper's Algorithm 1);
    'episode': none during an episode, updates_per_episode after it ends (the authors' code)."""
    updates_per_episode: int = 1000
    """Gradient updates after each episode, with update_schedule 'episode'."""
    reward_clip: float = 20.0
    """Rewards are clipped to +-reward_clip when sampled for an update; the buffer keeps raw ones."""
    td_loss: str = "mse"
    """Scalar TD loss: 'mse' or 'huber'."""
    grad_clip: float | None = None
    """Clip each module's gradient norm at this value (the reference uses 0.1 distributional); None: off."""

    # --- exploration (DESIGN.md §4) ---
    exploration: str = "epsilon"
    """'epsilon': eps = min(1, (step / steps_per_episode) ** (-1 / epsilon_exponent));
    'gaussian': greedy action plus N(0, gaussian_sigma) noise, clipped to the bounds;
    'none': the greedy action (of the noisy weights with noisy=True: parameter noise alone explores;
    it is redrawn after each update, so one draw acts until learning_starts)."""
    epsilon_exponent: float = 2.75
    """Exponent of the epsilon schedule."""
    epsilon_count: str = "steps"
    """What the epsilon schedule counts: 'steps' (eps from step / steps_per_episode, DESIGN.md §4)
    or 'episodes' (eps = min(1, episodes ** (-1 / epsilon_exponent)), the authors' code)."""
    steps_per_episode: int = 200
    """Steps of a typical episode: scales the epsilon schedule and the evaluation period."""
    gaussian_sigma: float = 0.25
    """Std of Gaussian action noise, in units of half the action range."""

    # --- Rainbow switches ---
    double: bool = False
    """Double Q-learning (eq. 5): online net picks a*, target net evaluates it."""
    dueling: bool = False
    """Dueling centroid values (eq. 9)."""
    dueling_operator: str = "max"
    """'max' (eq. 9), 'mean', or 'base_offset' (the reference's base support plus per-centroid
    offsets, no max term)."""
    per: bool = False
    """Proportional prioritized replay."""
    per_alpha: float = 0.1
    """Priority exponent alpha."""
    per_beta_start: float = 0.4
    """Importance-weight exponent at the start of training, annealed linearly..."""
    per_beta_end: float = 1.0
    """...to this value at total_steps."""
    per_eps: float = 1e-6
    """Added to every priority so no transition has zero probability."""
    per_weights: bool = True
    """Scale each sample's loss by its importance weight (normalised by the batch's max). False: as
    the authors' code, which computed the weights and never used them (no correction of the bias)."""
    distributional: bool = False
    """Quantile-regression value head: N x n_quantiles values (sec. 3.2)."""
    n_quantiles: int = 200
    """Q, the number of quantiles per centroid."""
    kappa: float = 1.0
    """Huber threshold of the quantile loss."""
    quantile_reduction: str = "sum"
    """'sum' over predicted quantiles (QR-DQN) or 'mean' (the reference: 1/Q of that)."""
    noisy: bool = False
    """Factorised Gaussian NoisyLinear layers with layer norm in the value module (epsilon stays)."""
    noisy_sigma0: float = 0.5
    """sigma_0 of factorised noisy layers."""
    value_layer_norm: bool = False
    """Layer normalisation before every hidden ReLU of the value module, as noisy=True already has,
    but with plain linear layers (not in the paper: a lever of the Hopper search, DESIGN.md 8.34)."""
    n_step: int = 1
    """Multi-step return length (eq. 8)."""

    # --- evaluation and logging ---
    eval_every: int = 2_000
    """Evaluate every this many environment steps (DESIGN.md §4: 10 x steps_per_episode)."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation, run as a vector of environments."""
    checkpoint_every: int = 10_000
    """Write a checkpoint every this many steps (and at the end)."""

    # --- speed levers: same arithmetic, different kernels (DESIGN.md §7) ---
    fused_adam: bool = True
    """Adam as one fused kernel over all parameters (False: PyTorch's per-parameter loop)."""
    fast_dropout: bool = True
    """The location module's dropout mask drawn with uniform_ (False: nn.Dropout's bernoulli_; the
    same distribution, other random draws)."""
    kernel_block_elements: int | None = 1 << 19
    """Without autograd, large [B, M, N] kernels are built in blocks of about this many entries
    (cache-sized); None builds every kernel in one go."""
    compile: bool = False
    """torch.compile the update's loss (forward and backward, fused elementwise kernels) and the
    greedy action: a few seconds to compile at the start, then faster steps (DESIGN.md 8.28)."""

    # --- a numerics lever ---
    matmul_precision: str = "auto"
    """'bf16': on the CPU, the MLPs' float32 matrix products computed by oneDNN with bfloat16 inside
    (float32 in and out, relative error about 2e-3), fast on CPUs with bf16 matrix units (AMX,
    AVX-512 bf16); 'float32': exact float32; 'auto': bf16 where the CPU has bf16 units, else float32.
    Measured to learn as well as float32 on Pendulum, 5 seeds (DESIGN.md 8.27). CUDA is unaffected."""

    extra: dict[str, Any] = field(default_factory=dict)
    """Free-form notes (why a value was chosen); never read by the agent."""

    def __post_init__(self) -> None:
        for name in ("value_hidden", "location_hidden"):  # lists (from JSON) become tuples
            widths = getattr(self, name)
            if isinstance(widths, list):
                setattr(self, name, tuple(widths))
        self.validate()

    def validate(self) -> None:
        """Raise ConfigError naming the first invalid field and what is accepted."""

        def need(ok: bool, name: str, accepted: str) -> None:
            if not ok:
                raise ConfigError(f"Config.{name}={getattr(self, name)!r} is invalid: expected {accepted}")

        def integer(x) -> bool:
            return isinstance(x, int) and not isinstance(x, bool)

        def number(x) -> bool:
            return isinstance(x, (int, float)) and not isinstance(x, bool) and x == x  # not NaN

        def within(name: str, low: float, high: float, closed_low=True, closed_high=True, what="a number"):
            x = getattr(self, name)
            ok = (
                number(x)
                and (low <= x if closed_low else low < x)
                and (x <= high if closed_high else x < high)
            )
            interval = f"{'[' if closed_low else '('}{low:g}, {high:g}{']' if closed_high else ')'}"
            need(ok, name, f"{what} in {interval}")

        positive_ints = [
            "total_steps",
            "n_centroids",
            "batch_size",
            "buffer_size",
            "updates_per_step",
            "updates_per_episode",
            "steps_per_episode",
            "n_quantiles",
            "n_step",
            "eval_every",
            "eval_episodes",
            "checkpoint_every",
        ]
        for name in positive_ints:
            need(integer(getattr(self, name)) and getattr(self, name) > 0, name, "a positive integer")
        need(
            integer(self.learning_starts) and self.learning_starts >= 0,
            "learning_starts",
            "a non-negative integer",
        )
        for name in ["beta", "lr", "lr_location", "reward_clip", "epsilon_exponent", "kappa", "noisy_sigma0"]:
            need(number(getattr(self, name)) and getattr(self, name) > 0, name, "a positive number")
        within("gamma", 0.0, 1.0)
        within("tau", 0.0, 1.0, closed_low=False)
        within("location_dropout", 0.0, 1.0, closed_high=False, what="a probability")
        within("per_alpha", 0.0, 1.0)
        within("per_beta_start", 0.0, 1.0)
        within("per_beta_end", 0.0, 1.0)
        need(
            number(self.gaussian_sigma) and self.gaussian_sigma >= 0,
            "gaussian_sigma",
            "a non-negative number",
        )
        need(number(self.per_eps) and self.per_eps > 0, "per_eps", "a positive number")
        need(
            self.grad_clip is None or (number(self.grad_clip) and self.grad_clip > 0),
            "grad_clip",
            "None or a positive number",
        )
        for name in ("value_hidden", "location_hidden"):
            widths = getattr(self, name)
            need(
                isinstance(widths, tuple) and len(widths) > 0 and all(integer(h) and h > 0 for h in widths),
                name,
                "a non-empty tuple of positive widths",
            )
        need(self.dueling_operator in DUELING_OPERATORS, "dueling_operator", f"one of {DUELING_OPERATORS}")
        need(self.td_loss in TD_LOSSES, "td_loss", f"one of {TD_LOSSES}")
        need(
            self.quantile_reduction in QUANTILE_REDUCTIONS,
            "quantile_reduction",
            f"one of {QUANTILE_REDUCTIONS}",
        )
        need(self.exploration in EXPLORATIONS, "exploration", f"one of {EXPLORATIONS}")
        need(self.update_schedule in UPDATE_SCHEDULES, "update_schedule", f"one of {UPDATE_SCHEDULES}")
        need(self.epsilon_count in EPSILON_COUNTS, "epsilon_count", f"one of {EPSILON_COUNTS}")
        need(self.batch_size <= self.buffer_size, "batch_size", f"at most buffer_size={self.buffer_size}")
        need(isinstance(self.task, str) and self.task != "", "task", "a Gymnasium environment id")
        need(
            self.kernel_block_elements is None
            or (integer(self.kernel_block_elements) and self.kernel_block_elements > 0),
            "kernel_block_elements",
            "None or a positive integer",
        )
        for name in BOOLEAN_FIELDS:
            need(isinstance(getattr(self, name), bool), name, "True or False")
        need(self.matmul_precision in MATMUL_PRECISIONS, "matmul_precision", f"one of {MATMUL_PRECISIONS}")
        need(self.scale in (*SCALES, CUSTOM), "scale", f"one of {(*SCALES, CUSTOM)}")
        need(isinstance(self.variant, str), "variant", "a variant name, or '' to name the switches")
        self._check_variant()

    def _check_variant(self) -> None:
        actual = {name: getattr(self, name) for name in SWITCHES}
        if self.variant == "":
            self.variant = variant_name(actual)
            return
        expected = variant_switches(self.variant)
        if expected["n_step"] > 1 and actual["n_step"] > 1:
            expected["n_step"] = actual["n_step"]  # 'nstep' means n > 1, whatever n
        if expected != actual:
            wrong = {name: actual[name] for name in SWITCHES if actual[name] != expected[name]}
            raise ConfigError(
                f"Config.variant={self.variant!r} does not match the switches {wrong}: set "
                f"variant={variant_name(actual)!r} (or '' to name the switches), or switch them as "
                f"{self.variant!r} does: {expected}"
            )

    # --- serialisation ---
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every field."""
        out = dataclasses.asdict(self)
        out["value_hidden"] = list(self.value_hidden)
        out["location_hidden"] = list(self.location_hidden)
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Config:
        """Rebuild a Config; unknown keys are an error naming them.

        Configs saved before `variant` and `scale` were fields kept them in `extra`; they move back.
        Configs saved before `matmul_precision` existed ran in float32, and load so.
        """
        data = dict(data)
        extra = dict(data.get("extra") or {})
        for name in ("variant", "scale"):
            if name not in data and name in extra:
                data[name] = extra.pop(name)
        data["extra"] = extra
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown Config fields {unknown}; accepted fields: {sorted(known)}")
        data.setdefault("scale", CUSTOM)  # an old config without these names; the variant is
        data.setdefault("variant", "")  # named from its switches
        data.setdefault("matmul_precision", "float32")  # (the default became "auto" later)
        return cls(**data)

    def __str__(self) -> str:
        rows = [(f.name, getattr(self, f.name)) for f in dataclasses.fields(self) if f.name != "extra"]
        width = max(len(name) for name, _ in rows)
        lines = [f"Config ({self.task}, {self.variant}, {self.scale} scale)", "-" * (width + 24)]
        lines += [f"{name:<{width}}  {value}" for name, value in rows]
        for key, why in self.extra.items():
            lines.append(f"# {key}: {why}")
        return "\n".join(lines)
