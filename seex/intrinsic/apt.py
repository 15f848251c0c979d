"""APT (Liu & Abbeel 2021), URLB-pixels variant: particle entropy of imagined states.

Inputs: the deterministic (GRU) states ``h`` of every imagined state reached,
``imagined.endo.deter[:, 1:]`` — ``M = N × H`` points (37.5k at the paper preset), one set for
the whole imagined batch. Reward of transition ``h → h + 1``: the particle reward of
``deter_{h+1}`` in that set (:mod:`seex.intrinsic.knn`: k = 12 nearest, the point itself
included as in the reference; distances divided by their running std; ``log(1 + mean)``).

No trained networks: as in the URLB-pixels variant (docs/architecture.md#baselines) the points
are the world model's own deterministic states, so ``update`` has nothing to do. Differs
deliberately in two ways: the kNN is computed block by block (same values, < 1 GB instead of
6.4 GB), and the reward carries no gradient into the imagined states (see ``knn``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from torch import Tensor, nn

from seex.intrinsic.knn import ParticleReward
from seex.nets.optim import Optimizer
from seex.types import Imagined, WorldModelOutput

if TYPE_CHECKING:
    from seex.intrinsic.config import PluginConfig
    from seex.world_model.base import WorldModel
    from seex.world_model.data import Batch


class APT(nn.Module):
    """kNN particle entropy over the imagined batch's deterministic states."""

    def __init__(self, config: PluginConfig, world_model: WorldModel, action_size: int,
                 scaler=None):
        super().__init__()
        settings = config.intrinsic
        self.particles = ParticleReward(settings.knn_k, settings.knn_rms, settings.knn_clip,
                                        settings.knn_memory_mb)
        self.scale = settings.scale

    def optimizers(self) -> dict[str, Optimizer]:
        """Nothing is trained."""
        return {}

    def update(self, data: Batch, output: WorldModelOutput) -> dict[str, Tensor]:
        """Nothing to train."""
        return {}

    def reward(self, imagined: Imagined) -> Tensor:
        """Particle reward of each reached state ``[N, H]`` (no gradient)."""
        deter = imagined.endo.deter[:, 1:]
        size, horizon = deter.shape[:2]
        reward = self.particles(deter.flatten(0, 1)).reshape(size, horizon)
        return self.scale * reward
