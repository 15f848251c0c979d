"""What ICM and RND share: rewards labelled on replay and learned by a reward head.

Subclasses give :meth:`ReplayLabelled.labels`: an intrinsic reward ``[B, T]`` for each replay
step ``t`` (the reward "received on arriving at ``o_t``", like ``batch["reward"]``) and a mask
of the steps that have one. A reward head ``r̂(s_t)`` — an MLP shaped like the world model's
reward head — regresses the labels from the posterior feature ``s_t`` (stop-gradient); in
imagination the reward of transition ``h → h + 1`` is ``r̂(s_{h+1})``, as for the extrinsic
reward head.

Deliberate difference from URLB-pixels: the reference overwrites ``data["reward"]`` with the
labels and trains the *world model's* reward head on them, whose gradients reshape the latent
space differently for every method. Here the head is the plug-in's own, on stop-gradient
features, so every method shares the same world-model training (and the world model's reward
head starts fresh, as for every method, in fine-tuning).
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING

from torch import Tensor, nn

from seex.behavior.returns import StreamNorm
from seex.nets import MLP
from seex.nets.optim import Optimizer
from seex.types import Imagined, WorldModelOutput, check_shape

if TYPE_CHECKING:
    from seex.intrinsic.config import PluginConfig
    from seex.world_model.base import WorldModel
    from seex.world_model.data import Batch


class ReplayLabelled(nn.Module, abc.ABC):
    """Base of :class:`~seex.intrinsic.icm.ICM` and :class:`~seex.intrinsic.rnd.RND`.

    Subclasses build their networks in ``__init__`` before calling :meth:`finish` (which makes
    the optimiser over every parameter) and implement :meth:`labels` and :meth:`model_loss`.
    """

    def __init__(self, config: PluginConfig, world_model: WorldModel, action_size: int):
        super().__init__()
        wm = config.world_model
        self.feat_size = world_model.endo.feat_size
        self.action_size = action_size
        self.head = MLP(self.feat_size, 1, wm.reward_layers, wm.reward_units)
        settings = config.intrinsic
        self.norm = StreamNorm(settings.momentum) if settings.normalize else None
        self.scale = settings.scale

    def finish(self, config: PluginConfig, scaler) -> None:
        optim = config.optim
        self.optimizer = Optimizer.from_config("intrinsic", self.parameters(), optim,
                                               optim.intrinsic_lr, scaler)

    def optimizers(self) -> dict[str, Optimizer]:
        """``{"intrinsic": ...}`` for checkpoints."""
        return {"intrinsic": self.optimizer}

    @abc.abstractmethod
    def labels(self, data: Batch, output: WorldModelOutput) -> tuple[Tensor, Tensor, Tensor]:
        """``(labels [B, T] detached, valid [B, T] float, model loss scalar)``."""

    def update(self, data: Batch, output: WorldModelOutput) -> dict[str, Tensor]:
        """Train the method's model and the reward head on the labels of this batch."""
        labels, valid, model_loss = self.labels(data, output)
        check_shape("intrinsic labels", labels, data.shape)
        feat = output.observed["endo"].post.feat().detach()
        predicted = self.head(feat).squeeze(-1).float()
        head_loss = ((predicted - labels).square() * valid).sum() / valid.sum().clamp(min=1.0)
        metrics = self.optimizer.step(model_loss + head_loss)
        return metrics | {"intrinsic/label": (labels * valid).sum().detach()
                          / valid.sum().clamp(min=1.0),
                          "intrinsic/head_loss": head_loss.detach()}

    def reward(self, imagined: Imagined) -> Tensor:
        """``r̂(s_{h+1})`` for each imagined transition ``[N, H]`` (optionally normalised)."""
        reward = self.head(imagined.endo.feat()[:, 1:]).squeeze(-1).float()
        if self.norm is not None:
            reward = self.norm(reward)
        return self.scale * reward
