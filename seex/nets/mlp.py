"""Multi-layer perceptron over arbitrary leading batch dims."""

from __future__ import annotations

from torch import Tensor, nn


class MLP(nn.Module):
    """``layers`` hidden layers of ``units`` (Linear → optional LayerNorm → ELU), then a Linear.

    Args:
        inputs: input size.
        outputs: output size.
        layers: number of hidden layers (0 gives a single Linear).
        units: hidden width.
        norm: LayerNorm before each activation (DreamerV2 heads use none).
    """

    def __init__(self, inputs: int, outputs: int, layers: int, units: int, norm: bool = False):
        super().__init__()
        blocks: list[nn.Module] = []
        width = inputs
        for _ in range(layers):
            blocks.append(nn.Linear(width, units))
            if norm:
                blocks.append(nn.LayerNorm(units))
            blocks.append(nn.ELU())
            width = units
        blocks.append(nn.Linear(width, outputs))
        self.net = nn.Sequential(*blocks)
        self.inputs, self.outputs = inputs, outputs

    def forward(self, x: Tensor) -> Tensor:
        """Map ``[..., inputs]`` to ``[..., outputs]``."""
        if x.shape[-1] != self.inputs:
            raise ValueError(f"MLP input: expected [..., {self.inputs}], got {tuple(x.shape)}")
        return self.net(x)
