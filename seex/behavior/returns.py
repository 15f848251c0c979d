"""Returns and normalisers as small, testable functions.

λ-return (DreamerV2 and URLB-pixels, with a constant discount since DMC episodes do not
terminate)::

    R_H = v(s_H),   R_h = ρ_h + γ [ (1 - λ) v(s_{h+1}) + λ R_{h+1} ]   for h = H-1 … 0

where ``ρ_h`` is the reward of state ``h``, received on arriving in it: the reward of the
transition ``s_{h-1} → s_h`` (:func:`state_rewards`). So ``R_{h+1}`` scores the action taken in
``s_h``, and ``v(s)`` estimates the reward of arriving in ``s`` plus the discounted rest.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from seex.types import check_shape


def lambda_returns(reward: Tensor, value: Tensor, discount: float, lam: float) -> Tensor:
    """λ-returns of imagined trajectories.

    Args:
        reward: ``[N, H]`` reward of each transition ``h → h + 1``.
        value: ``[N, H + 1]`` value of each state (the last one bootstraps).
        discount: γ.
        lam: λ.

    Returns:
        ``[N, H]`` return from each state ``0 … H-1``.
    """
    size, horizon = reward.shape
    check_shape("value", value, (size, horizon + 1))
    returns = []
    last = value[:, -1]
    for h in reversed(range(horizon)):
        last = reward[:, h] + discount * ((1.0 - lam) * value[:, h + 1] + lam * last)
        returns.append(last)
    return torch.stack(returns[::-1], 1)


def state_rewards(reward: Tensor, start: Tensor) -> Tensor:
    """Rewards of the states ``0 … H-1`` from rewards of the transitions ``h → h + 1``.

    ``ρ_0 = start`` (the start state's own reward), ``ρ_h = reward[:, h - 1]``. The last
    transition's reward leads into the bootstrap state ``s_H`` and is left out: ``v(s_H)``
    stands for it (URLB-pixels: ``lambda_return(reward[:-1], value[:-1], ...)`` with the
    rewards of the ``H + 1`` imagined states).

    Args:
        reward: ``[N, H]`` reward of each transition.
        start: ``[N]`` reward of each start state.

    Returns:
        ``[N, H]`` reward of each state ``0 … H-1``.
    """
    check_shape("start reward", start, (reward.shape[0],))
    return torch.cat([start[:, None].to(reward.dtype), reward[:, :-1]], 1)


def discount_weights(horizon: int, discount: float, device: torch.device | str) -> Tensor:
    """``[H]`` weights ``γ^h``: how much state ``h`` of a trajectory counts in the losses."""
    return discount ** torch.arange(horizon, device=device, dtype=torch.float32)


class StreamNorm(nn.Module):
    """Divide by a running mean of the magnitude: ``x / m`` with
    ``m ← momentum * m + (1 - momentum) * mean|x|`` (DreamerV2 / URLB-pixels reward norm).

    Args:
        momentum: of the running mean (0.95 in the reference).
        eps: floor of ``m``.
    """

    def __init__(self, momentum: float = 0.95, eps: float = 1e-8):
        super().__init__()
        self.momentum, self.eps = momentum, eps
        self.register_buffer("magnitude", torch.ones(()))

    def forward(self, x: Tensor, update: bool = True) -> Tensor:
        """Normalise ``x`` (any shape); with ``update`` first fold ``mean|x|`` into ``m``."""
        if update:
            batch = x.detach().abs().mean().float()
            self.magnitude.mul_(self.momentum).add_((1.0 - self.momentum) * batch)
        return x / self.magnitude.clamp(min=self.eps)
