"""APS (Liu & Abbeel 2021), URLB-pixels variant: successor features + particle entropy.

Inputs and targets:

* skills: ``Z`` = 5 dims, uniform on the unit sphere, resampled every 50 agent steps and at
  episode starts, stored in replay (:mod:`seex.intrinsic.skills`); actor and critic read
  ``s ⊕ z``;
* features ``φ(s) = normalize(MLP(s))`` (``layers`` × ``units``: 2 × 1224 at the paper preset)
  of the posterior feature ``s_t`` (stop-gradient), trained on replay to maximise
  ``⟨φ(s_t), z_t⟩`` with ``z_t`` the skill under which ``a_{t-1}`` was taken (the skill that
  led to ``s_t``); episode starts and steps without a skill are left out;
* reward of imagined transition ``h → h + 1`` under skill ``z``:
  ``r = particle_entropy(φ(s_{h+1}); k = 12) + ⟨z, φ(s_{h+1})⟩``, the entropy over all
  ``N × H`` reached states of the imagined batch (chunked kNN, no gradient; :mod:`knn`), the
  successor term differentiable in the state;
* fine-tuning: at the first extrinsic update (after the seed frames, acted with resampled
  skills) the task vector is the least-squares solution ``w = argmin_w ‖Φ w - r‖²`` over the
  batch's valid steps (``Φ = φ(s_t)`` ``[M, Z]``, ``r = r_t`` ``[M]``: the reward received on
  arriving at ``s_t``), normalised to the unit sphere, and fixed as the skill.

Deliberate difference from the reference: URLB's ``regress_meta`` calls
``torch.linalg.lstsq(reward, rep)``, i.e. it regresses the features on the reward (solves
``r x = Φ`` for a ``1 × Z`` row ``x``), which is not the task vector of ``r ≈ Φ w`` unless
``Φ`` is exactly proportional to ``r``. Here the regression is the right way round.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from seex.intrinsic.knn import ParticleReward
from seex.intrinsic.skills import valid_skills
from seex.nets import MLP
from seex.nets.optim import Optimizer
from seex.types import Imagined, WorldModelOutput, check_shape

if TYPE_CHECKING:
    from seex.intrinsic.config import PluginConfig
    from seex.world_model.base import WorldModel
    from seex.world_model.data import Batch


def task_vector(features: Tensor, reward: Tensor) -> Tensor:
    """Least squares ``argmin_w ‖features w - reward‖²`` normalised to unit length.

    Args:
        features: ``Φ`` ``[M, Z]``.
        reward: ``r`` ``[M]``.

    Returns:
        ``w / ‖w‖`` ``[Z]``.
    """
    solution = torch.linalg.lstsq(features.double(), reward.double()[:, None]).solution[:, 0]
    return nn.functional.normalize(solution, dim=0).float()


class APS(nn.Module):
    """Successor features φ and the particle entropy of φ (module docstring).

    ``successor`` (φ's MLP) is also needed in fine-tuning: the agent registers it under
    ``behavior.actor.successor`` as well so that it is transferred with the actor.
    """

    skill_kind = "sphere"

    def __init__(self, config: PluginConfig, world_model: WorldModel, action_size: int,
                 scaler=None):
        super().__init__()
        settings, optim = config.intrinsic, config.optim
        self.feat_size, self.skill_size = world_model.endo.feat_size, settings.skills
        self.successor = MLP(self.feat_size, self.skill_size, settings.layers, settings.units)
        self.particles = ParticleReward(settings.knn_k, settings.knn_rms, settings.knn_clip,
                                        settings.knn_memory_mb)
        self.scale = settings.scale
        self.optimizer = Optimizer.from_config("intrinsic", self.parameters(), optim,
                                               optim.intrinsic_lr, scaler)

    def optimizers(self) -> dict[str, Optimizer]:
        """``{"intrinsic": ...}`` for checkpoints."""
        return {"intrinsic": self.optimizer}

    def features(self, feat: Tensor) -> Tensor:
        """``φ(s)`` ``[..., Z]`` on the unit sphere."""
        return nn.functional.normalize(self.successor(feat).float(), dim=-1)

    def update(self, data: Batch, output: WorldModelOutput, skill: Tensor) -> dict[str, Tensor]:
        """One step of φ: maximise ``⟨φ(s_t), z_t⟩`` on the valid replay steps."""
        check_shape("replay skill", skill, (*data.shape, self.skill_size))
        phi = self.features(output.observed["endo"].post.feat().detach())
        valid = (valid_skills(skill) & ~data.is_first).float()
        alignment = ((phi * skill).sum(-1) * valid).sum() / valid.sum().clamp(min=1.0)
        return self.optimizer.step(-alignment) | {"intrinsic/alignment": alignment.detach()}

    def reward(self, imagined: Imagined, skill: Tensor) -> Tensor:
        """``entropy(φ(s_{h+1})) + ⟨z, φ(s_{h+1})⟩`` ``[N, H]`` for skills ``[N, Z]``."""
        phi = self.features(imagined.endo.feat()[:, 1:])
        size, horizon = phi.shape[:2]
        check_shape("imagination skill", skill, (size, self.skill_size))
        entropy = self.particles(phi.flatten(0, 1)).reshape(size, horizon)
        successor = (phi * skill[:, None].float()).sum(-1)
        return self.scale * (entropy + successor)

    def choose_skill(self, data: Batch, output: WorldModelOutput, skill: Tensor) -> Tensor | None:
        """The task vector regressed from the batch (``None`` without enough valid steps)."""
        valid = ~data.is_first
        if int(valid.sum()) < self.skill_size:
            return None
        with torch.no_grad():
            phi = self.features(output.observed["endo"].post.feat().detach())
        return task_vector(phi[valid], data.reward[valid])
