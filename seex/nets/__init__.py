"""Network building blocks: MLP, conv encoder/decoder, vectorised ensemble, distributions."""

from seex.nets.conv import ConvDecoder, ConvEncoder
from seex.nets.ensemble import EnsembleLinear, EnsembleMLP
from seex.nets.mlp import MLP

__all__ = ["MLP", "ConvDecoder", "ConvEncoder", "EnsembleLinear", "EnsembleMLP"]
