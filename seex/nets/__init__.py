"""Network building blocks: MLP, conv encoder/decoder, vectorised ensemble, distributions
(imported on first use; :mod:`seex.nets.config` is light)."""

from seex.lazy import exports

__getattr__, __dir__ = exports(
    __name__, "seex.nets.conv:ConvDecoder", "seex.nets.conv:ConvEncoder",
    "seex.nets.ensemble:EnsembleLinear", "seex.nets.ensemble:EnsembleMLP", "seex.nets.mlp:MLP")

__all__ = ["MLP", "ConvDecoder", "ConvEncoder", "EnsembleLinear", "EnsembleMLP"]  # noqa: F822
