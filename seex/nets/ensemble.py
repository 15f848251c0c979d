"""Vectorised ensembles: ``K`` independent layers evaluated in one batched matmul.

The weights of all heads live in one ``[K, in, out]`` tensor, so an ensemble of ``K`` MLPs costs
one matmul per layer (``addmm`` for the first, shared-input layer, ``baddbmm`` after it), never a
Python loop over heads.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor, nn


class EnsembleLinear(nn.Module):
    """``K`` independent affine maps ``[K, M, in]`` → ``[K, M, out]``.

    Each head is initialised like ``nn.Linear`` (uniform in ±1/sqrt(in)), independently.

    Args:
        heads: ensemble size ``K``.
        inputs: input size.
        outputs: output size.
    """

    def __init__(self, heads: int, inputs: int, outputs: int):
        super().__init__()
        bound = 1.0 / math.sqrt(inputs)
        self.weight = nn.Parameter(torch.empty(heads, inputs, outputs).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(heads, 1, outputs).uniform_(-bound, bound))
        self.heads, self.inputs, self.outputs = heads, inputs, outputs

    def forward(self, x: Tensor) -> Tensor:
        """Apply head ``k`` to ``x[k]``: ``[K, M, in]`` → ``[K, M, out]``."""
        if x.dim() != 3 or x.shape[0] != self.heads or x.shape[2] != self.inputs:
            raise ValueError(f"ensemble input: expected ({self.heads}, M, {self.inputs}), "
                             f"got {tuple(x.shape)}")
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleMLP(nn.Module):
    """``K`` MLPs (hidden layers with ``activation``, ELU by default) evaluated together on the
    same input.

    Args:
        heads: ensemble size ``K``.
        inputs: input size.
        outputs: output size.
        layers: hidden layers per head.
        units: hidden width.
        activation: of the hidden layers, e.g. ``torch.nn.functional.relu``.
    """

    def __init__(self, heads: int, inputs: int, outputs: int, layers: int, units: int,
                 activation: Callable[[Tensor], Tensor] = nn.functional.elu):
        super().__init__()
        self.activation = activation
        widths = [inputs] + [units] * layers + [outputs]
        self.layers = nn.ModuleList(
            EnsembleLinear(heads, a, b) for a, b in zip(widths[:-1], widths[1:], strict=True))
        self.heads, self.inputs, self.outputs = heads, inputs, outputs

    def forward(self, x: Tensor) -> Tensor:
        """Evaluate every head on ``x``: ``[..., in]`` → ``[K, ..., out]``."""
        if x.shape[-1] != self.inputs:
            raise ValueError(f"ensemble input: expected [..., {self.inputs}], "
                             f"got {tuple(x.shape)}")
        lead = x.shape[:-1]
        first = self.layers[0]
        # every head reads the same input: the first layer is one [M, in] @ [in, K·out] matmul
        # (no K-fold copy of the input, and its gradient sums over heads inside the matmul)
        weight = first.weight.transpose(0, 1).reshape(self.inputs, -1)
        h = torch.addmm(first.bias.reshape(-1), x.reshape(-1, self.inputs), weight)
        h = h.view(-1, self.heads, first.outputs).transpose(0, 1)  # [K, M, out]
        for layer in self.layers[1:]:
            h = layer(self.activation(h))
        return h.reshape(self.heads, *lead, self.outputs)
