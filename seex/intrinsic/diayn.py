"""DIAYN (Eysenbach et al. 2019), URLB-pixels variant: a discriminator of one-hot skills.

Inputs and targets:

* skills: ``Z`` = 50 one-hot vectors, resampled every 50 agent steps and at episode starts,
  stored in replay (:mod:`seex.intrinsic.skills`); the actor and critic read ``s ⊕ z``;
* discriminator ``q(z | s) = softmax(MLP(s))`` (``layers`` × ``units``: 2 × 1224 at the paper
  preset) on the posterior feature ``s_t`` (stop-gradient), trained with cross-entropy on the
  replay skill ``z_t`` under which ``a_{t-1}`` was taken (the skill that led to ``s_t``);
  episode starts and steps without a skill are left out;
* reward of imagined transition ``h → h + 1`` under skill ``z`` (fixed along a trajectory):
  ``log q(z | s_{h+1}) - log(1/Z)`` (differentiable in the state);
* fine-tuning: at the first extrinsic update (after the seed frames, acted with resampled
  skills as in pre-training) the skill with the best expected return on the batch — the
  highest mean task reward of the replay steps taken under it — is fixed for the rest.

Follows the reference's discriminator and reward; actor entropy 0.1 in the preset. The choice
of the fine-tuning skill from data is what URLB-pixels prescribes
(docs/architecture.md#baselines; URLB fixes a random skill); the estimate uses one replay batch.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from seex.intrinsic.skills import valid_skills
from seex.nets import MLP
from seex.nets.optim import Optimizer
from seex.types import Imagined, WorldModelOutput, check_shape

if TYPE_CHECKING:
    from seex.intrinsic.config import PluginConfig
    from seex.world_model.base import WorldModel
    from seex.world_model.data import Batch


def log_ratio(logits: Tensor, skill: Tensor) -> Tensor:
    """``log q(z | s) - log(1 / Z)`` from logits ``[..., Z]`` and one-hot skills ``[..., Z]``."""
    log_q = logits.float().log_softmax(-1)
    return (log_q * skill).sum(-1) + math.log(skill.shape[-1])


class DIAYN(nn.Module):
    """Skill discriminator on the world model's features (module docstring)."""

    skill_kind = "one_hot"

    def __init__(self, config: PluginConfig, world_model: WorldModel, action_size: int,
                 scaler=None):
        super().__init__()
        settings, optim = config.intrinsic, config.optim
        self.feat_size, self.skill_size = world_model.endo.feat_size, settings.skills
        self.discriminator = MLP(self.feat_size, self.skill_size, settings.layers,
                                 settings.units)
        self.scale = settings.scale
        self.optimizer = Optimizer.from_config("intrinsic", self.parameters(), optim,
                                               optim.intrinsic_lr, scaler)

    def optimizers(self) -> dict[str, Optimizer]:
        """``{"intrinsic": ...}`` for checkpoints."""
        return {"intrinsic": self.optimizer}

    def update(self, data: Batch, output: WorldModelOutput, skill: Tensor) -> dict[str, Tensor]:
        """One cross-entropy step of the discriminator on the replay skills."""
        check_shape("replay skill", skill, (*data.shape, self.skill_size))
        feat = output.observed["endo"].post.feat().detach()
        logits = self.discriminator(feat).float()
        valid = (valid_skills(skill) & ~data.is_first).float()
        log_q = (logits.log_softmax(-1) * skill).sum(-1)
        loss = -(log_q * valid).sum() / valid.sum().clamp(min=1.0)
        hits = (logits.argmax(-1) == skill.argmax(-1)).float()
        accuracy = (hits * valid).sum() / valid.sum().clamp(min=1.0)
        return self.optimizer.step(loss) | {"intrinsic/accuracy": accuracy.detach()}

    def reward(self, imagined: Imagined, skill: Tensor) -> Tensor:
        """``log q(z | s_{h+1}) - log(1/Z)`` ``[N, H]`` for skills ``[N, Z]``."""
        feat = imagined.endo.feat()[:, 1:]
        check_shape("imagination skill", skill, (feat.shape[0], self.skill_size))
        logits = self.discriminator(feat)
        return self.scale * log_ratio(logits, skill[:, None].expand(*feat.shape[:2], -1))

    def choose_skill(self, data: Batch, output: WorldModelOutput, skill: Tensor) -> Tensor | None:
        """The one-hot skill with the highest mean reward on the batch (``None`` if no step
        has a skill)."""
        valid = (valid_skills(skill) & ~data.is_first).float()
        if valid.sum() == 0:
            return None
        weights = skill * valid[..., None]
        totals = (weights * data.reward[..., None]).sum((0, 1))
        counts = weights.sum((0, 1))
        mean = torch.where(counts > 0, totals / counts.clamp(min=1.0),
                           torch.full_like(totals, -math.inf))
        return nn.functional.one_hot(mean.argmax(), self.skill_size).float()
