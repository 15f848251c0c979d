"""The one-branch Dreamer world model (baselines and the "without separation" ablation).

``L = Σ_t [ -ln q(o_t | z_t) - ln q(r_t | z_t) + KL(post ‖ prior) ]``: one :class:`Branch`
(stored as ``endo``) whose decoder gives only an image; the reward head reads the full feature.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from torch import Tensor

from seex.types import Observed
from seex.world_model.base import WorldModel
from seex.world_model.branch import Branch

if TYPE_CHECKING:
    from seex.world_model.config import WorldModelConfig
    from seex.world_model.data import Batch


class DreamerWorldModel(WorldModel):
    """One branch ``endo`` (encoder + RSSM with actions + image decoder) and a reward head.

    Args:
        config: world-model sizes and loss weights.
        action_size: ``A``.
        channels_last: convolutions in channels_last memory format.
    """

    branches = ("endo",)

    def __init__(self, config: WorldModelConfig, action_size: int, channels_last: bool = False):
        super().__init__(config, Branch(config, action_size, mask=False,
                                        channels_last=channels_last))

    def image_losses(self, data: Batch, observed: dict[str, Observed],
                     update: int) -> tuple[dict[str, Tensor], dict[str, float],
                                           dict[str, Tensor]]:
        """``wm/recon`` = ``-ln q(o_t | z_t)``."""
        mean, _ = self.endo.decode(observed["endo"].post.feat())
        return {"wm/recon": self.nll(data.image, mean)}, {"wm/recon": self.config.image_scale}, {}

    def reconstruct(self, data: Batch) -> dict[str, Tensor]:
        """``{"recon": [B, T, 3, S, S]}`` from the posteriors."""
        mean, _ = self.endo.decode(self.endo.observe(data).post.feat())
        return {"recon": mean}
