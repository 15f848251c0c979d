"""Typed configuration of an agent, its presets, and how they are merged.

The dataclass defaults are the ``paper`` values (URLB-pixels sizes, SeeX Table 2; see
``REFERENCE.md`` §4). A preset file ``seex/configs/preset/<name>.yaml`` holds only what differs
from them under its ``agent:`` key; ``key=value`` overrides come last. An unknown key or a value
of the wrong type is an error naming the valid keys. Every field carries its help text in
``metadata["help"]``; :func:`describe` lists them for the CLI.

Exo-Rec weight α: ``world_model.exo_rec_scale = None`` means "the domain's value" (paper §5.4:
3 for walker, 1 for quadruped and jaco), resolved from ``AgentConfig.domain`` by
:meth:`AgentConfig.exo_rec_alpha`. For ``toy`` we use 1 (see ``DOMAIN_EXO_REC``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from seex.errors import SeexError

PRESETS = ("debug", "small", "paper")
DOMAIN_EXO_REC = {"walker": 3.0, "quadruped": 1.0, "jaco": 1.0, "toy": 1.0}
PRECISIONS = ("fp32", "bf16", "fp16")
POLICY_INPUTS = ("endo", "both")
MASK_SQUASHES = ("sigmoid", "softmax")
INTRINSIC_TARGETS = ("embedding", "endo_stoch")


def _field(default: Any, help: str) -> Any:
    return field(default=default, metadata={"help": help})


def _check(name: str, value: Any, choices: tuple) -> None:
    if value not in choices:
        raise SeexError(f"{name}={value!r} is not valid; choose one of {list(choices)}")


@dataclass
class WorldModelConfig:
    """Sizes and loss weights of the world model (one branch or the separated pair)."""

    encoder_depth: int = _field(48, "channels of the first encoder conv (×1,2,4,8; embed 32×)")
    decoder_depth: int = _field(48, "channels of the last hidden decoder layer (×4,2,1)")
    deter: int = _field(200, "GRU (deterministic) state size D")
    hidden: int = _field(200, "hidden width around the GRU")
    stoch: int = _field(32, "number of categorical stochastic variables S")
    classes: int = _field(32, "classes per stochastic variable C")
    unimix: float = _field(0.0, "uniform mixture weight of the categoricals (0.01 = 1 %)")
    kl_balance: float = _field(0.8, "KL balancing: weight of the prior-training side")
    kl_free: float = _field(1.0, "free nats, applied to the batch-mean KL of each branch")
    endo_kl_scale: float = _field(
        1.0, "weight of KL(post+ ‖ prior+) (or the one branch's KL); for SeeX it starts at 1 "
        "and ramps to this value with the separation schedule")
    exo_kl_scale: float = _field(
        1.0, "SeeX: weight of KL(post- ‖ prior-); starts at 1 and ramps to this value with the "
        "separation schedule")
    exo_rec_scale: float | None = _field(
        None, "Exo-Rec weight α on -ln q(o|s-); null = the domain's value "
        "(walker 3, quadruped 1, jaco 1, toy 1)")
    separation_delay: int = _field(
        0, "SeeX: updates before the separation pressures start (Exo-Rec α = 0, KL weights 1)")
    separation_ramp: int = _field(
        0, "SeeX: updates over which α and the KL weights then ramp linearly to their values")
    kl_delay: int | None = _field(
        None, "SeeX: updates before the KL weights start ramping from 1 to endo_kl_scale / "
        "exo_kl_scale; null = separation_delay (the KL weights follow Exo-Rec's schedule)")
    kl_ramp: int | None = _field(
        None, "SeeX: updates of that KL ramp; null = separation_ramp")
    mask_squash: str = _field(
        "sigmoid", "final mask m from the 1×1 conv of the two masks: 'sigmoid' of its 3 "
        "outputs, or 'softmax' over endo/exo of its 6 outputs (same function class)")
    image_scale: float = _field(1.0, "weight of the (mixed) image reconstruction loss")
    inverse_scale: float = _field(
        0.0, "beyond the paper: weight of an inverse-dynamics head that predicts a_{t-1} from "
        "[s+_{t-1}, s+_t] (wm/inverse; it pulls what the actions move into s+); 0 = off, as in "
        "the paper")
    zero_actions: bool = _field(
        False, "control experiment: the world model (both RSSMs, the inverse head) is trained, "
        "filtered and imagined with all-zero actions while the agent acts normally; a "
        "separation the actions decide must fail under it")
    endo_kl_free: float | None = _field(
        None, "free nats of the endo KL alone; null = kl_free (0: extra content in s+ is "
        "never free)")
    exo_kl_free: float | None = _field(None, "free nats of the exo KL alone; null = kl_free")
    endo_rec_scale: float = _field(
        0.0, "beyond the paper: weight of the endo decoder's own reconstruction "
        "-ln q(o|s+) (wm/endo_rec), so the endo branch keeps learning where the mask is "
        "small; 0 = off, as in the paper")
    mask_action_scale: float = _field(
        0.0, "beyond the paper: weight of the action-dependence mask target (wm/mask_action): "
        "the endo prior is imagined open-loop with the batch's actions and with permuted ones, "
        "and the mask is trained (BCE) towards 1 where the two endo images differ and 0 where "
        "they agree; 0 = off")
    mask_action_steps: int = _field(
        3, "open-loop steps of the counterfactual imagination of wm/mask_action")
    mask_action_temperature: float = _field(
        0.02, "τ of the target y = 1 - exp(-Σ_c (ô+(a) - ô+(a'))² / τ)")
    mask_action_gate: float = _field(
        0.5, "nats per step the actions must save the endo prior (one-step, on the batch) for "
        "wm/mask_action to be fully on; it ramps in from half this value (so nothing is "
        "excluded before the actions are learned)")
    exo_adversary_scale: float = _field(
        0.0, "beyond the paper: weight of the exogeneity adversary: a head predicts a_{t-1} "
        "from [s-_{t-1}, s-_t] (wm/exo_adversary, trains the head only) and s- is trained "
        "to make it predict the batch-mean action (wm/exo_confusion, trains s- only); 0 = off")
    reward_scale: float = _field(1.0, "weight of the reward loss (when a reward is learned)")
    reward_layers: int = _field(4, "hidden layers of the reward head")
    reward_units: int = _field(400, "hidden width of the reward head")

    def __post_init__(self) -> None:
        _check("world_model.mask_squash", self.mask_squash, MASK_SQUASHES)
        if self.mask_action_steps < 1:
            raise SeexError("world_model.mask_action_steps must be at least 1, got "
                            f"{self.mask_action_steps}")
        if self.mask_action_temperature <= 0 or self.mask_action_gate < 0:
            raise SeexError("world_model.mask_action_temperature must be > 0 and "
                            "world_model.mask_action_gate >= 0")


@dataclass
class BehaviorConfig:
    """The actor-critic trained in imagination (DreamerV2)."""

    horizon: int = _field(15, "imagination horizon H")
    discount: float = _field(0.99, "discount γ")
    return_lambda: float = _field(0.95, "λ of the λ-returns")
    actor_layers: int = _field(4, "hidden layers of the actor")
    actor_units: int = _field(400, "hidden width of the actor")
    critic_layers: int = _field(4, "hidden layers of the critic")
    critic_units: int = _field(400, "hidden width of the critic")
    actor_entropy: float = _field(1e-4, "weight of the actor's entropy bonus")
    actor_min_std: float = _field(0.1, "minimum std of the actor's pre-tanh Normal")
    target_every: int = _field(100, "updates between copies of the critic into its target")


@dataclass
class IntrinsicConfig:
    """The intrinsic-reward module: the disagreement ensemble (SeeX §4.2, Plan2Explore) and the
    baselines' settings (``layers``/``units`` size each method's networks); reward norm."""

    heads: int = _field(5, "ensemble size K")
    target: str = _field(
        "embedding", "what the disagreement heads predict at t+1: 'embedding' (the encoder "
        "output h+_{t+1}, SeeX §4.2 and URLB-pixels) or 'endo_stoch' (the posterior's "
        "stochastic state, as DreamerV2's Plan2Explore offers)")
    layers: int = _field(1, "hidden layers per head")
    units: int = _field(1536, "hidden width of each head")
    scale: float = _field(1.0, "multiplier of the intrinsic reward")
    normalize: bool = _field(True, "divide the reward by a running mean of its magnitude")
    momentum: float = _field(0.95, "momentum of that running mean")
    outputs: int = _field(512, "RND: output size of the random target and the predictor")
    knn_k: int = _field(12, "APT/APS: neighbours k of the particle-entropy reward")
    knn_rms: bool = _field(True, "APT/APS: divide kNN distances by their running std")
    knn_clip: float = _field(0.0, "APT/APS: distances below this count as 0 (after rms)")
    knn_memory_mb: int = _field(256, "APT/APS: memory of one block of the chunked kNN (MiB)")
    skills: int = _field(50, "DIAYN: number of one-hot skills; APS: skill dimension")
    skill_every: int = _field(50, "DIAYN/APS: agent steps between skill resamples")

    def __post_init__(self) -> None:
        _check("intrinsic.target", self.target, INTRINSIC_TARGETS)


@dataclass
class OptimConfig:
    """Adam settings shared by all optimisers (SeeX Table 2)."""

    world_model_lr: float = _field(3e-4, "learning rate of the world model")
    actor_lr: float = _field(8e-5, "learning rate of the actor")
    critic_lr: float = _field(8e-5, "learning rate of the critic")
    intrinsic_lr: float = _field(3e-4, "learning rate of the intrinsic-reward heads")
    eps: float = _field(1e-5, "Adam epsilon")
    clip: float = _field(100.0, "gradient-norm clip")
    weight_decay: float = _field(1e-6, "Adam (L2) weight decay")


@dataclass
class AgentConfig:
    """Everything that shapes an agent; ``name`` picks the method."""

    name: str = _field("seex", "method: seex | dreamer | plan2explore | icm | rnd | lbs | apt "
                       "| diayn | aps")
    domain: str = _field("walker", "domain (walker | quadruped | jaco | toy): picks α")
    precision: str = _field("bf16", "bf16 | fp32 (| fp16 with a grad scaler, GPU only)")
    channels_last: bool = _field(False, "run convolutions in channels_last memory format")
    batch_size: int = _field(50, "sequences per update B")
    batch_length: int = _field(50, "steps per sequence T")
    policy_input: str = _field("endo", "what actor and critic read: endo (s+) | both ([s+, s-])")
    world_model: WorldModelConfig = field(default_factory=WorldModelConfig,
                                          metadata={"help": "world model"})
    behavior: BehaviorConfig = field(default_factory=BehaviorConfig,
                                     metadata={"help": "actor-critic"})
    intrinsic: IntrinsicConfig = field(default_factory=IntrinsicConfig,
                                       metadata={"help": "intrinsic reward"})
    optim: OptimConfig = field(default_factory=OptimConfig, metadata={"help": "optimisers"})

    def __post_init__(self) -> None:
        # ``name`` is checked against the registry by load_agent_config and make_agent, so that
        # building this light dataclass never imports torch.
        _check("domain", self.domain, tuple(DOMAIN_EXO_REC))
        _check("precision", self.precision, PRECISIONS)
        _check("policy_input", self.policy_input, POLICY_INPUTS)
        if self.policy_input == "both" and self.name != "seex":
            raise SeexError("policy_input=both needs the separated world model (name=seex)")

    def exo_rec_alpha(self) -> float:
        """α of Exo-Rec: ``world_model.exo_rec_scale`` or, if null, the domain's value."""
        if self.world_model.exo_rec_scale is not None:
            return float(self.world_model.exo_rec_scale)
        return DOMAIN_EXO_REC[self.domain]


def preset_values(preset: str) -> dict:
    """The ``agent:`` section of a packaged preset (what differs from the defaults)."""
    _check("preset", preset, PRESETS)
    text = resources.files("seex").joinpath("configs", "preset", f"{preset}.yaml").read_text()
    values = OmegaConf.to_container(OmegaConf.create(text)) or {}
    return values.get("agent") or {}


def agent_values(agent: str) -> dict:
    """The method settings of ``seex/configs/agent/<agent>.yaml`` (its ``agent:`` section
    without ``name``; empty when the method has no file), as the CLI applies them."""
    path = resources.files("seex").joinpath("configs", "agent", f"{agent}.yaml")
    if not path.is_file():
        return {}
    values = OmegaConf.to_container(OmegaConf.create(path.read_text())) or {}
    return {k: v for k, v in (values.get("agent") or {}).items() if k != "name"}


def ablation_values(ablation: str) -> dict:
    """The ``agent:`` section of ``seex/configs/ablation/<ablation>.yaml`` (``none``: empty).

    Raises:
        SeexError: no such ablation (the message lists the valid ones).
    """
    folder = resources.files("seex").joinpath("configs", "ablation")
    path = folder.joinpath(f"{ablation}.yaml")
    if not path.is_file():
        valid = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))
        raise SeexError(f"unknown ablation {ablation!r}; valid: {valid}")
    values = OmegaConf.to_container(OmegaConf.create(path.read_text())) or {}
    return values.get("agent") or {}


def load_agent_config(preset: str, agent: str, domain: str,
                      overrides: tuple[str, ...] | list[str] = (),
                      ablation: str = "none") -> AgentConfig:
    """Merge defaults ← method settings ← preset ← (name, domain) ← ablation ← ``key=value``
    overrides into an AgentConfig (the order of the CLI's defaults list: agent yaml, preset,
    ablation).

    Args:
        preset: ``debug`` | ``small`` | ``paper``.
        agent: the method name (``seex``, ``dreamer``, ``plan2explore``, ...).
        domain: ``walker`` | ``quadruped`` | ``jaco`` | ``toy``.
        overrides: dotted ``key=value`` strings relative to the agent config, e.g.
            ``world_model.deter=64``.
        ablation: an ablation preset of ``seex/configs/ablation/`` (``none`` = none).

    Raises:
        SeexError: unknown key (the message lists the valid keys), bad type or bad choice.
    """
    schema = OmegaConf.structured(AgentConfig)
    layers = [agent_values(agent), preset_values(preset), {"name": agent, "domain": domain},
              ablation_values(ablation), OmegaConf.from_dotlist(list(overrides))]
    merged = schema
    for layer in layers:
        merged = _merge(merged, layer)
    try:
        config = OmegaConf.to_object(merged)
    except OmegaConfBaseException as error:
        raise SeexError(f"invalid agent config: {error}") from None
    from seex.agent.agent import agent_names

    _check("name", config.name, agent_names())
    return config


def _merge(base: Any, layer: Any) -> Any:
    try:
        return OmegaConf.merge(base, layer)
    except OmegaConfBaseException as error:
        key = str(getattr(error, "full_key", None) or getattr(error, "key", None) or "?")
        section = key.rsplit(".", 1)[0] if "." in key else ""
        where = f" of {section}" if section in SECTIONS and section else ""
        valid = ", ".join(valid_keys(section))
        reason = str(error.msg).splitlines()[0]
        raise SeexError(f"agent config: bad key or value {key!r} ({reason}); "
                        f"valid keys{where}: {valid}") from None


SECTIONS: dict[str, type] = {"": AgentConfig, "world_model": WorldModelConfig,
                             "behavior": BehaviorConfig, "intrinsic": IntrinsicConfig,
                             "optim": OptimConfig}


def valid_keys(section: str = "") -> list[str]:
    """Field names of a config section (``""`` = the top level, or e.g. ``world_model``)."""
    cls = SECTIONS.get(section, AgentConfig)
    return [f.name for f in dataclasses.fields(cls)]


def describe(config: Any = None, prefix: str = "") -> list[tuple[str, Any, str]]:
    """``(dotted key, value, help)`` for every field, for ``--help`` listings."""
    config = config if config is not None else AgentConfig()
    rows = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            rows += describe(value, f"{prefix}{f.name}.")
        else:
            rows.append((f"{prefix}{f.name}", value, f.metadata.get("help", "")))
    return rows
