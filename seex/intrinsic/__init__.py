"""Intrinsic rewards, one short file per method, and their registry.

An intrinsic reward is an ``nn.Module`` built as ``INTRINSIC[name](config, world_model,
action_size, scaler)`` that implements::

    update(data: Batch, output: WorldModelOutput) -> dict[str, Tensor]   # train on replay
    reward(imagined: Imagined) -> Tensor [N, H]                        # label imagination
    optimizers() -> dict[str, Optimizer]                                # for checkpoints

The keys of :data:`INTRINSIC` are agent names; a new baseline adds one file and one line here.
Agents in :data:`SEPARATED` use SeeX's separated world model, all others the one-branch one.
"""

from seex.intrinsic.disagreement import Disagreement, disagreement

INTRINSIC = {
    "seex": Disagreement,
    "plan2explore": Disagreement,
}
SEPARATED = ("seex",)

__all__ = ["INTRINSIC", "SEPARATED", "Disagreement", "disagreement"]
