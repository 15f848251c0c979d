"""Particle-based entropy (APT, APS): the kNN reward, computed block by block.

For ``M`` points ``x_i`` the reward is (URLB ``PBE`` with ``knn_avg``)::

    d_ij   = ‖x_i - x_j‖₂            over all j, the point itself included (d_ii = 0)
    D_i    = the k smallest d_ij     (URLB keeps the self-distance among the k)
    D_i   ← D_i / σ  if rms          (σ: running std of every kNN distance seen, URLB ``RMS``)
    D_i   ← max(D_i - clip, 0)
    r_i    = log(1 + mean_k D_i)

The reference builds the dense ``M × M`` matrix (``M ≈ 40k`` imagined states at the paper
preset: 6.4 GB). :func:`knn_distances` takes the top-k of one block of rows at a time, sized so
that a block's distance matrix stays within ``memory_mb``; the result equals the dense one.
The reward is a constant for the actor (computed without gradient): differentiating the dense
matrix is exactly the memory cost this avoids; the actor still gets dynamics gradients through
the critic's values.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from seex.types import check_shape


def knn_distances(x: Tensor, k: int, memory_mb: float = 256.0) -> Tensor:
    """The ``k`` smallest Euclidean distances of every point to the set, itself included.

    Args:
        x: points ``[M, F]``.
        k: neighbours (at most ``M``).
        memory_mb: budget of one block's ``[rows, M]`` distance matrix (fp32), in MiB.

    Returns:
        ``[M, k]`` ascending distances (column 0 is the self-distance, 0).
    """
    with torch.autocast(x.device.type, enabled=False):  # rank in fp32, not bf16
        return _knn_distances(x.detach().float(), min(k, x.shape[0]), memory_mb)


def _knn_distances(x: Tensor, k: int, memory_mb: float) -> Tensor:
    size = x.shape[0]
    rows = max(1, int(memory_mb * 2**20 // (4 * 4 * max(size, 1))))  # ≤ 4 [rows, M] fp32 temps
    squared = x.square().sum(-1)
    blocks = []
    for start in range(0, size, rows):
        block = x[start:start + rows]
        d2 = torch.addmm(squared[None], block, x.T, alpha=-2.0).add_(
            squared[start:start + rows, None])
        index = d2.topk(k, dim=1, largest=False).indices
        del d2
        # exact distances of the chosen neighbours (the expanded form above only ranks them)
        exact = (block[:, None] - x[index]).norm(dim=-1)
        blocks.append(exact.sort(dim=1).values)
    return torch.cat(blocks)


def dense_knn_distances(x: Tensor, k: int) -> Tensor:
    """The reference computation (``torch.cdist`` of all pairs); for tests on small ``M``."""
    x = x.detach().float()
    distances = torch.cdist(x, x, compute_mode="donot_use_mm_for_euclid_dist")
    return distances.topk(min(k, x.shape[0]), dim=1, largest=False).values


class RunningStats(nn.Module):
    """Running mean and variance over all values seen (URLB ``RMS``: batch moments merged
    with counts), updated before it is read."""

    def __init__(self, eps: float = 1e-4):
        super().__init__()
        self.register_buffer("mean", torch.zeros(()))
        self.register_buffer("var", torch.ones(()))
        self.register_buffer("count", torch.full((), eps))

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Fold ``x`` (any shape) in; return the updated ``(mean, std)``."""
        x = x.detach().float()
        batch_mean, batch_var, batch_count = x.mean(), x.var(unbiased=False), x.numel()
        delta = batch_mean - self.mean
        total = self.count + batch_count
        new_mean = self.mean + delta * batch_count / total
        moment = (self.var * self.count + batch_var * batch_count
                  + delta.square() * self.count * batch_count / total)
        self.mean.copy_(new_mean)
        self.var.copy_(moment / total)
        self.count.copy_(total)
        return self.mean.clone(), self.var.sqrt()


class ParticleReward(nn.Module):
    """``r_i = log(1 + mean_k max(D_i / σ - clip, 0))`` over a set of points (see module doc).

    Args:
        k: neighbours.
        rms: divide distances by their running std.
        clip: subtracted from the (normalised) distances, floored at 0.
        memory_mb: block budget of :func:`knn_distances`.
    """

    def __init__(self, k: int, rms: bool, clip: float, memory_mb: float):
        super().__init__()
        self.k, self.clip, self.memory_mb = k, clip, memory_mb
        self.stats = RunningStats() if rms else None

    def forward(self, x: Tensor) -> Tensor:
        """Rewards ``[M]`` of points ``[M, F]`` (no gradient)."""
        check_shape("particle points", x, (None, None))
        with torch.no_grad():
            distances = knn_distances(x, self.k, self.memory_mb)
            if self.stats is not None:
                distances = distances / (self.stats(distances)[1] + 1e-8)
            distances = (distances - self.clip).clamp(min=0.0)
            return torch.log1p(distances.mean(-1))
