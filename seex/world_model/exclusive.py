"""Exclusive separation: terms beyond the paper that make SeeX's split follow the actions.

With the paper's objective (eq. 8-10) the mask takes whatever one decoder draws better per
pixel; an object that moves by itself costs the endogenous prior no more than the exogenous one,
so nothing keeps it out of ``s⁺`` (``docs/separation.md``). Every term here is off by default
(scale 0, the paper's SeeX); the preset ``ablation=exclusive`` turns them on.

* ``wm/mask_action`` — the action-dependence target of the mask. From each posterior state
  ``s⁺_t`` the endogenous prior is imagined ``k`` steps open-loop twice: with the batch's own
  actions ``a_{t:t+k}`` and with the action windows of other starts (a random permutation),
  with the same sampling noise, and both are decoded (no gradient). Where the two endo images
  agree the content does not depend on the actions; where they differ it does::

      y_{t+k} = 1 - exp(-Σ_c (ô⁺(a) - ô⁺(a'))² / τ)            per pixel, in [0, 1)

  and the final mask of frame ``t + k`` (from the posteriors) is trained towards it,
  ``Σ_pixels mean_c BCE(m, y)`` per frame (windows that cross an episode start are left out).
  The term is gated on the endogenous prior actually using the actions: the one-step action
  information ``ι`` (:func:`action_nats`, nats per step) must exceed half of
  ``mask_action_gate``; the gate rises linearly to 1 at ``mask_action_gate``. Before that the
  counterfactual images agree everywhere and the target would act as an area prior (measured:
  such a prior collapses the mask to 0).
* ``wm/endo_rec`` — ``-ln N(o; ô⁺, 1)``, the endo decoder's own reconstruction, so that the
  endo branch keeps learning the image where the mask is small (a branch that receives no
  gradient drifts: measured, its error on the agent grew from 44 to 9700 after a mask collapse).
* ``wm/exo_adversary`` / ``wm/exo_confusion`` — the EX-BMDP condition that ``s⁻`` carries no
  information about the actions: a head predicts ``a_{t-1}`` from ``[s⁻_{t-1}, s⁻_t]``
  (posterior features, gradient stopped: the head alone learns from ``wm/exo_adversary``) and
  ``s⁻`` is trained to make the frozen head predict the batch-mean action
  (``wm/exo_confusion``: a bounded confusion loss, its gradient reaches only the exo encoder
  and RSSM).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.func import functional_call

from seex.nets import MLP
from seex.nets.distributions import categorical_kl
from seex.rssm import RSSM
from seex.types import State


def windows(x: Tensor, steps: int) -> Tensor:
    """``x [B, T, ...]`` → ``[B, T - k, k, ...]``: for each start ``t < T - k`` the entries
    ``t + 1 … t + k`` (with replay's convention, the actions that lead to ``o_{t+1} … o_{t+k}``)."""
    length = x.shape[1] - steps
    return torch.stack([x[:, j + 1:length + j + 1] for j in range(steps)], 2)


def check_length(length: int, steps: int, term: str, what: str) -> None:
    """Raise a ``ValueError`` naming the loss ``term`` unless the sequences (``length``) are
    longer than its ``steps`` (``what`` they are)."""
    if length <= steps:
        raise ValueError(f"{term} needs sequences longer than its {steps} {what}, got "
                         f"batch_length {length}")


def open_loop_starts(post: State, action: Tensor | None, is_first: Tensor, steps: int,
                     term: str) -> tuple[State, Tensor | None, Tensor]:
    """The starts of a ``k``-step open-loop imagination: every posterior with ``k`` steps
    after it.

    Args:
        post: posteriors ``[B, T]``.
        action: ``[B, T, A]`` (``action[:, t] = a_{t-1}``), or ``None`` (action-free).
        is_first: ``[B, T]``.
        steps: ``k``.
        term: the loss term that imagines, for the error message.

    Returns:
        ``(start [N], plans [N, k, A] or None, valid [B, T - k])`` with ``N = B · (T - k)``
        (start-major: start ``t`` of row ``b`` is entry ``b · (T - k) + t``); ``plans`` holds
        the actions ``a_t … a_{t+k-1}`` that lead to ``o_{t+1} … o_{t+k}``; ``valid`` is false
        for the windows that cross an episode start.

    Raises:
        ValueError: the sequences are not longer than ``k``.
    """
    length = post.batch_shape[1]
    check_length(length, steps, term, "open-loop steps")
    start = post.map(lambda x: x[:, :length - steps]).flatten()
    plans = None if action is None else windows(action, steps).flatten(0, 1)
    return start, plans, ~windows(is_first, steps).any(-1)


def open_loop(rssm: RSSM, start: State, plans: Tensor | None, steps: int,
              noise: Callable[[], Tensor] | None = None) -> State:
    """The prior rolled ``k`` steps from ``start [N]`` with the actions ``plans [N, k, A]``
    (``None`` for an action-free RSSM): the state after the last step ``[N]``. ``noise``
    draws each step's sampling noise (default: fresh)."""
    state = start
    for j in range(steps):
        state = rssm.img_step(state, None if plans is None else plans[:, j],
                              None if noise is None else noise())
    return state


@torch.no_grad()
def action_dependence(rssm: RSSM, decode, post: State, action: Tensor, is_first: Tensor,
                      steps: int, temperature: float) -> tuple[Tensor, Tensor]:
    """The target ``y`` of ``wm/mask_action`` (module docstring), without gradient.

    Args:
        rssm: the endogenous RSSM.
        decode: the endo decoder, ``feat [..., F] → (image [..., 3, S, S], logits)``.
        post: endo posteriors ``[B, T]``.
        action: ``[B, T, A]`` (``action[:, t] = a_{t-1}``).
        is_first: ``[B, T]``.
        steps: ``k`` open-loop steps.
        temperature: ``τ``.

    Returns:
        ``(y [B, T - k, S, S], valid [B, T - k] bool)``, for frames ``k … T - 1``.
    """
    start, own, valid = open_loop_starts(post, action, is_first, steps, "wm/mask_action")
    other = own[torch.randperm(len(own), device=own.device)]
    state = State.stack([start, start], 0).flatten()  # [2N]: own actions, then other ones

    def noise() -> Tensor:  # the same sampling noise for both: only the actions differ
        half = torch.rand(len(own), rssm.stoch, rssm.classes, device=own.device)
        return torch.cat([half, half], 0)

    state = open_loop(rssm, state, torch.cat([own, other], 0), steps, noise)
    image = decode(state.feat())[0].float()
    real, counter = image.chunk(2)
    distance = (real - counter).square().sum(-3)
    target = 1.0 - torch.exp(-distance / temperature)
    return target.view(*valid.shape, *target.shape[-2:]), valid


@torch.no_grad()
def action_nats(rssm: RSSM, post: State, prior: State, action: Tensor,
                is_first: Tensor) -> Tensor:
    """One-step action information of the endogenous prior on a batch (nats per step).

    ``mean KL(post_t ‖ prior(s_{t-1}, a'_{t-1})) - mean KL(post_t ‖ prior(s_{t-1}, a_{t-1}))``
    with ``a'`` the batch's actions permuted across all steps, over the steps that do not start
    an episode: 0 for a prior that ignores the actions.
    """
    previous = post.map(lambda x: x[:, :-1]).flatten()
    taken = action[:, 1:].flatten(0, 1)
    other = taken[torch.randperm(len(taken), device=taken.device)]
    counter = rssm.img_step(previous, other)
    target = post.logits[:, 1:].flatten(0, 1)
    gap = (categorical_kl(target, counter.logits)
           - categorical_kl(target, prior.logits[:, 1:].flatten(0, 1)))
    inside = (~is_first[:, 1:]).flatten().float()
    return (gap * inside).sum() / inside.sum().clamp(min=1.0)


def gate(nats: float, threshold: float) -> float:
    """0 below ``threshold / 2`` nats, 1 from ``threshold`` on, linear between (1 if the
    threshold is 0)."""
    if threshold <= 0:
        return 1.0
    return min(1.0, max(0.0, 2.0 * nats / threshold - 1.0))


def mask_action_loss(mask_logit: Tensor, target: Tensor, valid: Tensor) -> Tensor:
    """``Σ_pixels mean_c BCE(σ(logit), y)``, averaged over the valid frames.

    Args:
        mask_logit: pre-squash logit of the final mask ``[B, T', 3, S, S]``.
        target: ``y`` ``[B, T', S, S]``.
        valid: ``[B, T']`` bool.
    """
    bce = F.binary_cross_entropy_with_logits(
        mask_logit.float(), target[:, :, None].expand_as(mask_logit), reduction="none")
    per_frame = bce.mean(-3).flatten(-2).sum(-1)
    weight = valid.float()
    return (per_frame * weight).sum() / weight.sum().clamp(min=1.0)


def weighted_average(x: Tensor, weight: Tensor) -> Tensor:
    """Mean of ``x [..., A]`` over the entries ``[...]``, weighted by ``weight [...]``: ``[A]``."""
    return (x * weight[..., None]).sum(tuple(range(weight.dim()))) / weight.sum().clamp(min=1.0)


def explained_variance(loss: Tensor, target: Tensor, average: Tensor, weight: Tensor) -> Tensor:
    """How much of the actions a head reads off its input (detached): ``1 - loss / spread``.

    Args:
        loss: the head's weighted mean of ``½ ‖â - a‖²`` (a scalar).
        target: the actions ``a`` ``[..., A]``.
        average: their weighted mean ``ā`` ``[A]`` (:func:`weighted_average`).
        weight: ``[...]``, the entries that count.

    Returns:
        1 = the head predicts the actions exactly; ≤ 0 = no better than ``ā``; 0 when the
        actions do not vary (the zero-action control: nothing to explain).
    """
    count = weight.sum().clamp(min=1.0)
    spread = ((0.5 * (target - average).square().sum(-1) * weight).sum() / count).detach()
    return torch.where(spread > 1e-6, 1.0 - loss.detach() / spread.clamp(min=1e-6),
                       torch.zeros_like(spread))


class ExoAdversary(nn.Module):
    """A head predicting ``a_{t-1}`` from ``[s⁻_{t-1}, s⁻_t]`` (module docstring).

    Args:
        feat_size: ``F⁻``.
        action_size: ``A``.
        layers, units: the head's MLP.
    """

    def __init__(self, feat_size: int, action_size: int, layers: int, units: int):
        super().__init__()
        self.head = MLP(2 * feat_size, action_size, layers, units)

    def losses(self, feat: Tensor, action: Tensor,
               is_first: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``(wm/exo_adversary, wm/exo_confusion, r2)`` from exo posterior features
        ``[B, T, F⁻]``, actions ``[B, T, A]`` and ``is_first [B, T]``; ``r2`` is the head's
        explained variance of the actions (1 = it reads them off ``s⁻``; ≤ 0 = it cannot; 0
        when the actions do not vary)."""
        pairs = torch.cat([feat[:, :-1], feat[:, 1:]], -1)
        target = action[:, 1:].float()
        inside = (~is_first[:, 1:]).float()
        count = inside.sum().clamp(min=1.0)

        def mean(x: Tensor) -> Tensor:
            return (x * inside).sum() / count

        error = 0.5 * (self.head(pairs.detach()).float() - target).square().sum(-1)
        frozen = {name: p.detach() for name, p in self.head.named_parameters()}
        fooled = functional_call(self.head, frozen, (pairs,)).float()
        average = weighted_average(target, inside)
        confusion = 0.5 * (fooled - average).square().sum(-1)
        head_loss = mean(error)
        return (head_loss, mean(confusion),
                explained_variance(head_loss, target, average, inside))
