"""World models: the one-branch Dreamer and SeeX's separated (endo + exo) model.

Importing this package (or its light :mod:`seex.world_model.config`) does not import torch; the
models are imported when first used.
"""

from seex.lazy import exports

__getattr__, __dir__ = exports(
    __name__, "seex.world_model.base:WorldModel", "seex.world_model.branch:Branch",
    "seex.world_model.data:Batch", "seex.world_model.data:prepare_batch",
    "seex.world_model.dreamer:DreamerWorldModel", "seex.world_model.separated:MaskMixer",
    "seex.world_model.separated:SeparatedWorldModel")

__all__ = ["Batch", "Branch", "DreamerWorldModel", "MaskMixer", "SeparatedWorldModel",  # noqa: F822
           "WorldModel", "prepare_batch"]
