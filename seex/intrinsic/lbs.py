"""LBS, latent Bayesian surprise (Mazzaglia et al. 2022), URLB-pixels variant.

Inputs and targets (replay batch, ``action[:, t]`` is ``a_{t-1}``):

* predictor ``g(s_t, a_t) = MLP(s_t ⊕ a_t)`` (``layers`` × ``units``, 4 × 400 at the paper
  preset) with ``s_t`` the posterior feature (stop-gradient) and ``a_t = action[:, t + 1]`` the
  action taken in it;
* target: the surprise of the next step, ``KL(post_{t+1} ‖ prior_{t+1})`` summed over the
  stochastic variables (the raw KL: no balancing, no free nats; stop-gradient), where
  ``prior_{t+1}`` is the world model's prediction from ``(s_t, a_t)``; pairs that cross an
  episode start are left out; loss ``mean (g - KL)²``;
* reward of imagined transition ``h → h + 1``: ``g(s_h, a_h)`` (differentiable in the states
  and actions, like Plan2Explore's), divided by a running mean of its magnitude (0.95).

Follows the reference: a regressor of the per-step KL used as reward in imagination, where
the true posterior is unavailable.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from seex.behavior.returns import StreamNorm
from seex.nets import MLP
from seex.nets.distributions import categorical_kl
from seex.nets.optim import Optimizer
from seex.types import Imagined, WorldModelOutput

if TYPE_CHECKING:
    from seex.intrinsic.config import PluginConfig
    from seex.world_model.base import WorldModel
    from seex.world_model.data import Batch


class LBS(nn.Module):
    """Regressor of the next step's KL(post ‖ prior) from the current feature and action."""

    def __init__(self, config: PluginConfig, world_model: WorldModel, action_size: int,
                 scaler=None):
        super().__init__()
        settings, optim = config.intrinsic, config.optim
        self.feat_size = world_model.endo.feat_size
        self.predictor = MLP(self.feat_size + action_size, 1, settings.layers, settings.units)
        self.norm = StreamNorm(settings.momentum) if settings.normalize else None
        self.scale = settings.scale
        self.optimizer = Optimizer.from_config("intrinsic", self.parameters(), optim,
                                               optim.intrinsic_lr, scaler)

    def optimizers(self) -> dict[str, Optimizer]:
        """``{"intrinsic": ...}`` for checkpoints."""
        return {"intrinsic": self.optimizer}

    def predict(self, feat: Tensor, action: Tensor) -> Tensor:
        """``g(s, a)``: ``[..., F]``, ``[..., A]`` → ``[...]``."""
        return self.predictor(torch.cat([feat, action.to(feat.dtype)], -1)).squeeze(-1).float()

    def update(self, data: Batch, output: WorldModelOutput) -> dict[str, Tensor]:
        """One step of the regressor on the batch's surprises."""
        endo = output.observed["endo"]
        surprise = categorical_kl(endo.post.logits[:, 1:].detach(),
                                  endo.prior.logits[:, 1:].detach())
        predicted = self.predict(endo.post.feat()[:, :-1].detach(), data.action[:, 1:])
        valid = (~data.is_first[:, 1:]).float()
        loss = ((predicted - surprise).square() * valid).sum() / valid.sum().clamp(min=1.0)
        return self.optimizer.step(loss) | {"intrinsic/surprise": surprise.mean().detach()}

    def reward(self, imagined: Imagined) -> Tensor:
        """Predicted surprise of each imagined transition ``[N, H]``."""
        reward = self.predict(imagined.endo.feat()[:, :-1], imagined.action)
        if self.norm is not None:
            reward = self.norm(reward)
        return self.scale * reward
