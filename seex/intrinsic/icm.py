"""ICM (Pathak et al. 2017), URLB-pixels variant: forward-model error on encoder embeddings.

Inputs and targets (replay batch, ``action[:, t]`` is ``a_{t-1}``):

* forward model ``f(e_t, a_t) = MLP(e_t ⊕ a_t)`` (``layers`` × ``units``, 1 × 1536 at the paper
  preset) predicting ``e_{t+1}``, where ``e_t = E(o_t)`` is the world model's encoder
  embedding, **stop-gradient** (inputs and target), and ``a_t = action[:, t + 1]`` is the
  action taken in ``o_t``; pairs crossing an episode start (``is_first[:, t+1]``) are left out;
* loss: ``mean_t ‖e_{t+1} - f(e_t, a_t)‖²`` (mean over dims);
* label of replay step ``t + 1``: ``r = log(1 + ‖e_{t+1} - f(e_t, a_t)‖₂)``, computed before
  this step's update; step 0 of each sequence (and episode starts) have no label;
* behaviour reward: the plug-in's reward head ``r̂(s_{h+1})`` (see
  :mod:`seex.intrinsic.labelled`), divided by a running mean of its magnitude (momentum 0.95).

Follows the reference's forward model and reward. The reference also trains an inverse model
(predicting ``a_t`` from ``e_t, e_{t+1}``); it never enters the reward, and on stop-gradient
world-model embeddings it cannot shape them, so it is left out. Differs (on purpose) in where
the labels are learned: see :mod:`seex.intrinsic.labelled`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor

from seex.intrinsic.labelled import ReplayLabelled
from seex.nets import MLP
from seex.types import WorldModelOutput

if TYPE_CHECKING:
    from seex.intrinsic.config import PluginConfig
    from seex.world_model.base import WorldModel
    from seex.world_model.data import Batch


def forward_error(predicted: Tensor, target: Tensor) -> Tensor:
    """ICM's reward ``log(1 + ‖target - predicted‖₂)``: ``[..., E]`` × 2 → ``[...]``."""
    return torch.log1p((target.float() - predicted.float()).norm(dim=-1))


class ICM(ReplayLabelled):
    """Forward model on stop-gradient embeddings + reward head (module docstring)."""

    def __init__(self, config: PluginConfig, world_model: WorldModel, action_size: int,
                 scaler=None):
        super().__init__(config, world_model, action_size)
        settings = config.intrinsic
        self.embed_size = world_model.endo.encoder.outputs
        self.forward_model = MLP(self.embed_size + action_size, self.embed_size,
                                 settings.layers, settings.units)
        self.finish(config, scaler)

    def predict(self, embed: Tensor, action: Tensor) -> Tensor:
        """``f(e_t, a_t)``: ``[..., E]``, ``[..., A]`` → ``[..., E]``."""
        return self.forward_model(torch.cat([embed, action.to(embed.dtype)], -1))

    def labels(self, data: Batch, output: WorldModelOutput) -> tuple[Tensor, Tensor, Tensor]:
        embed = output.observed["endo"].embed.detach()
        predicted = self.predict(embed[:, :-1], data.action[:, 1:])
        target = embed[:, 1:].float()
        valid = (~data.is_first[:, 1:]).float()
        loss = ((predicted.float() - target).square().mean(-1) * valid).sum() / valid.sum().clamp(
            min=1.0)
        labels = torch.zeros(data.shape, device=embed.device)
        labels[:, 1:] = forward_error(predicted.detach(), target)
        mask = torch.zeros(data.shape, device=embed.device)
        mask[:, 1:] = valid
        return labels, mask, loss
