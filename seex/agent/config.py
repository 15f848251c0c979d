"""Typed configuration of an agent, its presets, and how they are merged.

:class:`AgentConfig` composes the options of the parts, each defined beside its part:
:class:`~seex.world_model.config.WorldModelConfig`,
:class:`~seex.behavior.config.BehaviorConfig`, :class:`~seex.intrinsic.config.IntrinsicConfig`
and :class:`~seex.nets.config.OptimConfig` (re-exported here). The dataclass defaults are the
``paper`` values (URLB-pixels sizes, SeeX Table 2; see
docs/architecture.md#networks-and-hyper-parameters). A preset file
``seex/configs/preset/<name>.yaml`` holds only what differs from them under its ``agent:`` key;
``key=value`` overrides come last. An unknown key or a value of the wrong type is an error
naming the valid keys. Every field carries its help text in ``metadata["help"]``;
:func:`describe` lists them for the CLI.

Exo-Rec weight α: ``world_model.exo_rec_scale = None`` means "the domain's value" (paper §5.4:
3 for walker, 1 for quadruped and jaco), resolved from ``AgentConfig.domain`` by
:meth:`AgentConfig.exo_rec_alpha`. For ``toy`` we use 1 (see ``DOMAIN_EXO_REC``).

Light: nothing here imports torch (method names are checked against
:mod:`seex.intrinsic.registry`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib import resources
from typing import Any

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from seex.behavior.config import BehaviorConfig
from seex.errors import SeexError
from seex.intrinsic import registry
from seex.intrinsic.config import INTRINSIC_TARGETS, IntrinsicConfig
from seex.machine import PRECISIONS
from seex.nets.config import OptimConfig
from seex.options import check_choice, opt, rows
from seex.world_model.config import DOMAIN_EXO_REC, MASK_SQUASHES, WorldModelConfig

POLICY_INPUTS = ("endo", "both")

__all__ = ["CONFIG_GROUPS", "DOMAIN_EXO_REC", "INTRINSIC_TARGETS", "MASK_SQUASHES",
           "AgentConfig", "BehaviorConfig", "IntrinsicConfig", "OptimConfig", "WorldModelConfig",
           "describe", "group_order", "group_values", "load_agent_config", "preset_values",
           "valid_keys"]


@dataclass
class AgentConfig:
    """Everything that shapes an agent; ``name`` picks the method."""

    name: str = opt("seex", "method: seex | dreamer | plan2explore | icm | rnd | lbs | apt "
                    "| diayn | aps, an installed plug-in (entry points 'seex.intrinsic') or a "
                    "plug-in's import string package.module:Class")
    domain: str = opt("walker", "domain (walker | quadruped | jaco | toy): picks α")
    precision: str = opt("auto", "auto (bf16 where the device computes it natively, else fp32) "
                         "| bf16 | fp32 (| fp16 with a grad scaler, CUDA only)")
    precision_auto: bool = opt(False, "set by seex: the run's precision was resolved from auto "
                                      "on its machine, so a snapshot of it resolves auto again "
                                      "where it is loaded")
    channels_last: bool = opt(False, "run convolutions in channels_last memory format")
    batch_size: int = opt(50, "sequences per update B")
    batch_length: int = opt(50, "steps per sequence T")
    policy_input: str = opt("endo", "what actor and critic read: endo (s+) | both ([s+, s-])")
    world_model: WorldModelConfig = opt(WorldModelConfig(), "world model")
    behavior: BehaviorConfig = opt(BehaviorConfig(), "actor-critic")
    intrinsic: IntrinsicConfig = opt(IntrinsicConfig(), "intrinsic reward")
    optim: OptimConfig = opt(OptimConfig(), "optimisers")

    def __post_init__(self) -> None:
        # ``name`` is checked against the registry by load_agent_config and make_agent; a
        # plug-in's world model is known once its class is imported (make_agent checks it)
        check_choice("domain", self.domain, DOMAIN_EXO_REC)
        check_choice("precision", self.precision, PRECISIONS)
        check_choice("policy_input", self.policy_input, POLICY_INPUTS)
        builtin = self.name == registry.DREAMER or self.name in registry.BUILTIN
        if builtin and self.name not in registry.SEPARATED:
            if self.policy_input == "both":
                raise SeexError("policy_input=both needs the separated world model (name=seex)")
            check_one_branch(self.name, self.world_model)
        self.check_steps("openloop_scale", "openloop_steps", "the open-loop terms imagine "
                         "from the posteriors that have k steps after them")
        self.check_steps("inverse_steps_scale", "inverse_steps", "wm/inverse_steps reads "
                         "windows of up to K steps inside a sequence")
        self.check_steps("access_steps", "access_steps", "the exo prior is rolled from the "
                         "posterior before the last k steps")

    def check_steps(self, scale: str, steps: str, why: str) -> None:
        """A world-model term that is on (option ``scale`` > 0) and looks ``steps`` steps ahead
        needs sequences longer than that."""
        value = getattr(self.world_model, steps)
        if getattr(self.world_model, scale) > 0 and value >= self.batch_length:
            raise SeexError(f"world_model.{steps} ({value}) must be less than batch_length "
                            f"({self.batch_length}): {why}")

    def exo_rec_alpha(self) -> float:
        """α of Exo-Rec: ``world_model.exo_rec_scale`` or, if null, the domain's value."""
        return self.world_model.exo_rec_alpha(self.domain)


#: World-model terms only the separated world model has (the one-branch one would ignore them).
SEPARATED_TERMS = ("mask_action_scale", "exo_adversary_scale", "endo_rec_scale",
                   "contingency_scale", "openloop_scale", "inverse_steps_scale",
                   "access_steps")


def check_one_branch(name: str, world_model: WorldModelConfig) -> None:
    """Refuse the separated model's terms (``ablation=exclusive`` / ``contingency`` /
    ``openloop``, ``world_model.inverse_steps_scale``) for a method with the one-branch world
    model, where they would silently do nothing."""
    found = [key for key in SEPARATED_TERMS if getattr(world_model, key) > 0]
    if found:
        terms = ", ".join(f"world_model.{key}" for key in found)
        raise SeexError(f"{terms} > 0 needs the separated world model, and agent {name!r} uses "
                        "the one-branch one: use agent=seex, or drop the ablation "
                        "(exclusive, contingency, openloop) or the overrides that set them")


#: The config groups that set agent options, as the commands' defaults lists name them.
CONFIG_GROUPS = ("agent", "preset", "ablation")


def group_order() -> list[str]:
    """:data:`CONFIG_GROUPS` in the order ``seex pretrain``'s defaults list
    (``seex/configs/pretrain.yaml``) applies them: :func:`load_agent_config` merges in the same
    order, so the order is written once."""
    text = resources.files("seex").joinpath("configs", "pretrain.yaml").read_text()
    defaults = OmegaConf.to_container(OmegaConf.create(text))["defaults"]
    return [key for entry in defaults if isinstance(entry, dict) for key in entry
            if key in CONFIG_GROUPS]


def group_values(group: str, choice: str) -> dict:
    """The ``agent:`` section of ``seex/configs/<group>/<choice>.yaml`` (what the choice sets).

    Raises:
        SeexError: no such preset or ablation (the message lists the valid ones); a method
            without a file (a plug-in) has no settings of its own.
    """
    folder = resources.files("seex").joinpath("configs", group)
    path = folder.joinpath(f"{choice}.yaml")
    if not path.is_file():
        if group == "agent":
            return {}
        valid = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))
        raise SeexError(f"unknown {group} {choice!r}; valid: {valid}")
    values = OmegaConf.to_container(OmegaConf.create(path.read_text())) or {}
    return values.get("agent") or {}


def preset_values(preset: str) -> dict:
    """The ``agent:`` section of a packaged preset (what differs from the defaults)."""
    return group_values("preset", preset)


def load_agent_config(preset: str, agent: str, domain: str,
                      overrides: tuple[str, ...] | list[str] = (),
                      ablation: str = "none") -> AgentConfig:
    """Merge defaults ← the config groups in the order of the CLI's defaults list (method
    settings with its name, preset, ablation: :func:`group_order`) ← the domain ←
    ``key=value`` overrides into an AgentConfig.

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
    choices = {"agent": agent, "preset": preset, "ablation": ablation}
    groups = {group: group_values(group, choice) for group, choice in choices.items()}
    groups["agent"] = {**groups["agent"], "name": agent}
    layers = [*(groups[group] for group in group_order()), {"domain": domain},
              OmegaConf.from_dotlist(list(overrides))]
    merged = schema
    for layer in layers:
        merged = _merge(merged, layer)
    try:
        config = OmegaConf.to_object(merged)
    except OmegaConfBaseException as error:
        raise SeexError(f"invalid agent config: {error}") from None
    registry.check_method(config.name)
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


def describe(config: Any = None) -> list[tuple[str, Any, str]]:
    """``(dotted key, value, help)`` for every field, for ``--help`` listings."""
    return rows(config if config is not None else AgentConfig())
