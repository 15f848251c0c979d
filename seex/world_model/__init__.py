"""World models: the one-branch Dreamer and SeeX's separated (endo + exo) model."""

from seex.world_model.base import WorldModel
from seex.world_model.branch import Branch
from seex.world_model.data import Batch, prepare_batch
from seex.world_model.dreamer import DreamerWorldModel
from seex.world_model.separated import MaskMixer, SeparatedWorldModel

__all__ = ["Batch", "Branch", "DreamerWorldModel", "MaskMixer", "SeparatedWorldModel",
           "WorldModel", "prepare_batch"]
