"""Multi-step inverse dynamics on the endogenous embedding: a supplement beyond the paper.

Off by default (``world_model.inverse_steps_scale = 0``: no head, as in the paper). A head g
reads how the endogenous encoder's embedding ``e⁺ = E⁺(o)`` changed over ``k`` steps, with ``k``
one-hot, and predicts the action taken at the start of the window (after the multi-step inverse
models of AC-State, Lamb et al. 2022)::

    â_t = g(e⁺_{t+k} - e⁺_t, onehot(k)),    k = 1 … K    (K = ``world_model.inverse_steps``)

``wm/inverse_steps`` is ``½ ‖â_t - a_t‖²`` averaged over every window ``(b, t, k)`` with
``t + k < T`` that lies inside one episode (no episode start at ``t + 1 … t + k``). In replay's
convention ``a_t`` is ``action[:, t + 1]``, the action that led to ``o_{t+1}``; the targets are
:meth:`~seex.world_model.base.WorldModel.seen_actions`, zeros under ``world_model.zero_actions``
(the control). ``wm/inverse_steps_r2`` is g's explained variance of the actions over the same
windows (0 when they do not vary).

What it is for: it only speeds up the grounding of ``E⁺`` in the actions, which the
contingency and open-loop separation variants (``docs/separation.md``) rely on; it makes no
split by itself. Like the one-step inverse head (``world_model.inverse_scale``, ``wm/inverse``,
on ``[e⁺_{t-1}, e⁺_t]``) it reads the encoder's embedding, never the RSSM state (``h_t`` was fed
``a_{t-1}``), so its gradient reaches only the endogenous encoder and g: not the RSSMs, the
decoders, the mask or the exogenous branch (``tests/test_inverse_steps.py``), and it cannot
reach its floor on frames that do not move (``tests/test_world_model.py``). All
``Σ_k (T - k)`` windows of a batch go through g in one call.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from seex.nets import MLP
from seex.world_model.exclusive import check_length, explained_variance, weighted_average

TERM = "wm/inverse_steps"


def step_windows(embed: Tensor, action: Tensor, is_first: Tensor,
                 steps: int) -> tuple[Tensor, Tensor, Tensor]:
    """Every window ``(t, k)``, ``k = 1 … K``, ``t + k < T``, of a batch, ``k``-major.

    Args:
        embed: the embeddings ``e⁺`` ``[B, T, E]``.
        action: ``[B, T, A]`` (``action[:, t] = a_{t-1}``).
        is_first: ``[B, T]``.
        steps: ``K``.

    Returns:
        ``(inputs [B, W, E + K], targets [B, W, A], valid [B, W])`` with ``W = Σ_k (T - k)``:
        window ``(t, k)`` holds ``[e⁺_{t+k} - e⁺_t, onehot(k)]``, the action ``a_t`` and
        whether no episode starts at ``t + 1 … t + k``.

    Raises:
        ValueError: the sequences are not longer than ``K``.
    """
    length = embed.shape[1]
    check_length(length, steps, TERM, "steps")
    starts = is_first.long().cumsum(1)  # episode starts at 0 … t
    codes = torch.eye(steps, dtype=embed.dtype, device=embed.device)
    inputs, targets, valid = [], [], []
    for k in range(1, steps + 1):
        change = embed[:, k:] - embed[:, :-k]
        inputs.append(torch.cat([change, codes[k - 1].expand(*change.shape[:2], steps)], -1))
        targets.append(action[:, 1:length - k + 1])
        valid.append(starts[:, k:] == starts[:, :-k])
    return torch.cat(inputs, 1), torch.cat(targets, 1), torch.cat(valid, 1)


class InverseSteps(nn.Module):
    """The head g of ``wm/inverse_steps`` (module docstring).

    Args:
        embed_size: ``E`` of the endogenous encoder.
        action_size: ``A``.
        steps: ``K``.
        layers, units: g's MLP (the one-step inverse head's sizes).
    """

    def __init__(self, embed_size: int, action_size: int, steps: int, layers: int, units: int):
        super().__init__()
        self.steps = steps
        self.head = MLP(embed_size + steps, action_size, layers, units)

    def losses(self, embed: Tensor, action: Tensor, is_first: Tensor) -> tuple[Tensor, Tensor]:
        """``(wm/inverse_steps, r2)`` from the endo embeddings ``[B, T, E]``, the actions the
        world model sees ``[B, T, A]`` and ``is_first [B, T]``; ``r2`` is g's explained
        variance of the actions over the valid windows (detached)."""
        inputs, target, valid = step_windows(embed, action, is_first, self.steps)
        target = target.float()
        weight = valid.float()
        error = 0.5 * (self.head(inputs).float() - target).square().sum(-1)
        loss = (error * weight).sum() / weight.sum().clamp(min=1.0)
        return loss, explained_variance(loss, target, weighted_average(target, weight), weight)
