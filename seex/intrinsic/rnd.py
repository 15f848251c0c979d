"""RND (Burda et al. 2019), URLB-pixels variant: error of a predictor of a random network.

Inputs and targets (replay batch):

* input of both networks: the image ``o_t`` (``x/255 - 0.5``), normalised per channel by a
  ``BatchNorm2d`` without affine parameters (batch statistics while training, running ones in
  the state dict) and clamped to ``[-5, 5]``; it is the raw pixels, so the world model is not
  involved at all (no gradient can reach it);
* target ``g(o_t)``: a frozen, randomly initialised copy of the encoder architecture + MLP
  (``layers`` × ``units``) to ``outputs`` = 512 dims; predictor ``p(o_t)``: the same shape,
  trained on ``mean_d (p(o_t) - g(o_t))²`` over every step of the batch;
* label of replay step ``t``: ``err_t / σ`` with ``err_t = mean_d (p(o_t) - g(o_t))²`` computed
  before this step's update and ``σ`` the running std of all errors seen (URLB ``RMS``);
* behaviour reward: the plug-in's reward head ``r̂(s_{h+1})`` (:mod:`seex.intrinsic.labelled`);
  no further reward normalisation (``normalize: false`` in the preset), as in the reference.

Follows the reference (observation normalisation, clamp, error / running std); differs only in
where the labels are learned (see ``labelled``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from seex.intrinsic.knn import RunningStats
from seex.intrinsic.labelled import ReplayLabelled
from seex.nets import MLP, ConvEncoder
from seex.types import WorldModelOutput

if TYPE_CHECKING:
    from seex.intrinsic.config import PluginConfig
    from seex.world_model.base import WorldModel
    from seex.world_model.data import Batch


def rnd_labels(error: Tensor, stats: RunningStats) -> Tensor:
    """``error / (σ + 1e-8)`` after folding ``error`` into the running ``stats``."""
    return error / (stats(error)[1] + 1e-8)


class RND(ReplayLabelled):
    """Random target, trained predictor, observation normaliser and reward head."""

    def __init__(self, config: PluginConfig, world_model: WorldModel, action_size: int,
                 scaler=None):
        super().__init__(config, world_model, action_size)
        settings, wm = config.intrinsic, config.world_model
        self.observation_norm = nn.BatchNorm2d(3, affine=False)
        self.predictor = self._network(wm.encoder_depth, wm.image_size, settings)
        self.target = self._network(wm.encoder_depth, wm.image_size,
                                    settings).requires_grad_(False)
        self.stats = RunningStats()
        self.finish(config, scaler)

    @staticmethod
    def _network(depth: int, image_size: int, settings) -> nn.Sequential:
        encoder = ConvEncoder(depth, image_size=image_size)
        return nn.Sequential(encoder, MLP(encoder.outputs, settings.outputs, settings.layers,
                                          settings.units))

    def error(self, image: Tensor) -> Tensor:
        """``mean_d (p(o) - g(o))²`` for images ``[B, T, 3, S, S]`` → ``[B, T]``."""
        size = image.shape[:2]
        flat = self.observation_norm(image.flatten(0, 1).float()).clamp(-5.0, 5.0)
        with torch.no_grad():
            target = self.target(flat).float()
        predicted = self.predictor(flat).float()
        return (predicted - target).square().mean(-1).reshape(size)

    def labels(self, data: Batch, output: WorldModelOutput) -> tuple[Tensor, Tensor, Tensor]:
        error = self.error(data.image)
        labels = rnd_labels(error.detach(), self.stats)
        return labels, torch.ones_like(labels), error.mean()
