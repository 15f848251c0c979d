"""Options of the intrinsic-reward plug-ins, beside them, and what a plug-in is built from.

One section (``agent.intrinsic.*``) serves every method: the disagreement ensemble's sizes
(SeeX §4.2, Plan2Explore), which also size the baselines' networks, the reward normalisation,
and the options of single methods (RND's outputs, APT/APS's kNN, DIAYN/APS's skills).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from seex.options import check_choice, opt

if TYPE_CHECKING:
    from seex.nets.config import OptimConfig
    from seex.world_model.config import WorldModelConfig

INTRINSIC_TARGETS = ("embedding", "endo_stoch")
HEAD_LOSSES = ("norm", "mse")
#: Activations of the disagreement heads' hidden layers.
HEAD_ACTIVATIONS = ("relu", "elu")


@dataclass
class IntrinsicConfig:
    """The intrinsic-reward module: the disagreement ensemble (SeeX §4.2, Plan2Explore) and the
    baselines' settings (``layers``/``units`` size each method's networks); reward norm."""

    heads: int = opt(5, "ensemble size K")
    target: str = opt(
        "embedding", "what the disagreement heads predict at t+1: 'embedding' (the encoder "
        "output h+_{t+1}, SeeX §4.2 and URLB-pixels) or 'endo_stoch' (the posterior's "
        "stochastic state, as DreamerV2's Plan2Explore offers)")
    head_loss: str = opt(
        "norm", "what the disagreement heads minimise: 'norm', the L2 norm of each head's error "
        "averaged over heads and pairs (URLB-pixels' Plan2Explore), or 'mse', each head's mean "
        "squared error summed over heads (the fixed-variance Gaussian likelihood of SeeX §4.2)")
    action_input: bool = opt(True, "the disagreement heads read the action beside the feature "
                                   "(URLB-pixels, SeeX §4.2); false: the feature alone")
    head_activation: str = opt("relu", "activation of the disagreement heads' hidden layers: "
                                       "relu (URLB-pixels' Plan2Explore) or elu")
    layers: int = opt(1, "hidden layers per head")
    units: int = opt(1536, "hidden width of each head")
    scale: float = opt(1.0, "multiplier of the intrinsic reward")
    normalize: bool = opt(True, "divide the reward by a running mean of its magnitude")
    momentum: float = opt(0.95, "momentum of that running mean")
    outputs: int = opt(512, "RND: output size of the random target and the predictor")
    knn_k: int = opt(12, "APT/APS: neighbours k of the particle-entropy reward")
    knn_rms: bool = opt(True, "APT/APS: divide kNN distances by their running std")
    knn_clip: float = opt(0.0, "APT/APS: distances below this count as 0 (after rms)")
    knn_memory_mb: int = opt(256, "APT/APS: memory of one block of the chunked kNN (MiB)")
    skills: int = opt(50, "DIAYN: number of one-hot skills; APS: skill dimension")
    skill_every: int = opt(50, "DIAYN/APS: agent steps between skill resamples")

    def __post_init__(self) -> None:
        check_choice("intrinsic.target", self.target, INTRINSIC_TARGETS)
        check_choice("intrinsic.head_loss", self.head_loss, HEAD_LOSSES)
        check_choice("intrinsic.head_activation", self.head_activation, HEAD_ACTIVATIONS)


class PluginConfig(Protocol):
    """What a plug-in reads of the agent config it is built with (``seex.agent.AgentConfig``
    has these sections, among others)."""

    intrinsic: IntrinsicConfig
    optim: OptimConfig
    world_model: WorldModelConfig
