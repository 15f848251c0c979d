"""Open-loop separation: Iso-Dream's isolation by prediction, as terms of SeeX's loss.

A separation term beyond the paper (``ablation=openloop``; ``docs/separation.md``), after
Iso-Dream (Pan et al., NeurIPS 2022). The paper's mask compares the two decoders on the
posteriors, which both see the frame, so either branch can draw either disc of ``toy_reach``
(``docs/separation.md``). Here the branches are compared on what they *predict*: from the
posteriors at ``t - k`` both priors are rolled ``k`` steps open-loop
(``world_model.openloop_steps``, default 3), the endogenous one with the batch's actions
``a_{t-k} … a_{t-1}``, the exogenous one without, and both predictions are decoded::

    (ô⁺ₖ, l⁺ₖ) = D⁺(ŝ⁺_t),  (ô⁻ₖ, l⁻ₖ) = D⁻(ŝ⁻_t),  m̃ = M(l⁺ₖ, l⁻ₖ)

``m̃`` is the mask of the prior features: the same mixer ``M`` and decoders' mask channels as the
final mask ``m``, applied to the open-loop predictions, so what trains ``m̃`` shapes ``m``'s
networks on another input. Two terms, each its own key and scale:

* ``wm/openloop_recon`` — ``-ln N(o_t; m̃ ⊙ ô⁺ₖ + (1 - m̃) ⊙ ô⁻ₖ, 1)``, the real frame ``o_t``
  (never the endo posterior against the exo prior: that comparison survives the zero-action
  control), averaged over the windows that do not cross an episode start. Weight
  ``world_model.openloop_scale``.
* ``wm/openloop_mask`` — ``Σ_{pixels, channels} m̃`` per frame, averaged likewise. Weight ``λ``
  (``world_model.openloop_mask_scale``). In the reconstruction's units: on one pixel and
  channel a hard ``m̃`` pays ``λ`` for the endo side and gains ``½ (e⁻² - e⁺²)`` of the scaled
  reconstruction, so the exo prediction is the default and the endo one takes a pixel only where
  it predicts it better by more than ``λ / openloop_scale``. Only the endo prior can predict the
  agent (its motion comes from the actions); both can predict the Lissajous look-alike (it
  follows its own past), so ``λ`` sends it to the exo side; with zeroed actions
  (``world_model.zero_actions``) the endo prior has no advantage anywhere and ``m̃`` goes to 0.

Both scales follow the separation schedule (``world_model.separation_delay`` / ``_ramp``), as
Exo-Rec does (nothing is imagined while the schedule is at 0): before the priors have learned
anything neither predicts better and ``λ`` alone would push the mask networks to 0.

Where the gradients go (``tests/test_openloop.py``):

* The start posteriors are gradient-stopped: neither term reaches the encoders or the posterior
  heads, or the posteriors through the steps before ``t - k``.
* ``wm/openloop_recon`` trains, through the predicted images, both priors' transitions
  (``transition_in``, GRU, prior head: the open-loop rollout, as Iso-Dream trains its dynamics
  by their open-loop predictions) and both decoders' image channels; through ``m̃`` the mixer
  and the decoders' mask channels. The mask is decoded from the *detached* prior features (each
  decoder runs on ``[feat, feat.detach()]`` in one batch, image from the first half, mask logits
  from the second), so the mask never shapes the dynamics: a prior is not rewarded for states
  whose mask the decoder happens to draw small or large.
* ``wm/openloop_mask`` reaches only the mask path: the mixer and the decoders through their
  mask-logit channels (not their image channels, not the RSSMs).

Under ``world_model.zero_actions`` the endo rollout is given :meth:`WorldModel.seen_actions`
(zeros; the RSSM zeroes its input too). Cost: one rollout of all ``B · (T - k)`` starts at once
(a loop over the ``k`` steps only) and a decoder pass per branch over ``2 · B · (T - k)`` frames.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from seex.nets.distributions import gaussian_nll
from seex.nets.mix import mix_images
from seex.types import State
from seex.world_model.exclusive import open_loop, open_loop_starts

if TYPE_CHECKING:
    from seex.world_model.branch import Branch

TERM = "wm/openloop_recon"
#: The mask from the two decoders' mask logits (the separated model's ``MaskMixer``).
Mixer = Callable[[Tensor, Tensor], Tensor]


def open_loop_priors(endo: Branch, exo: Branch, endo_post: State, exo_post: State,
                     action: Tensor, is_first: Tensor, steps: int) -> tuple[State, State, Tensor]:
    """Both priors rolled ``k`` steps from the gradient-stopped posteriors (module docstring).

    Args:
        endo, exo: the two branches.
        endo_post, exo_post: their posteriors ``[B, T]``.
        action: the actions the endo prior is given ``[B, T, A]`` (``action[:, t] = a_{t-1}``;
            the world model's :meth:`~seex.world_model.base.WorldModel.seen_actions`).
        is_first: ``[B, T]``.
        steps: ``k``.

    Returns:
        ``(endo [B, T - k], exo [B, T - k], valid [B, T - k])``: entry ``t`` is the prediction
        of frame ``t + k`` from the posteriors at ``t``; ``valid`` is false for the windows that
        cross an episode start.
    """
    start, plans, valid = open_loop_starts(endo_post.detach(), action, is_first, steps, TERM)
    exo_start = open_loop_starts(exo_post.detach(), None, is_first, steps, TERM)[0]
    predicted = (open_loop(endo.rssm, start, plans, steps),
                 open_loop(exo.rssm, exo_start, None, steps))
    return (*(state.map(lambda x: x.unflatten(0, valid.shape)) for state in predicted), valid)


def decode_prediction(branch: Branch, feat: Tensor) -> tuple[Tensor, Tensor]:
    """``(image, mask logits)`` ``[..., 3, S, S]`` of a branch's decoder on predicted
    features ``[..., F]``: the image with gradient into the features, the mask logits from the
    detached features (one decoder pass over both)."""
    image, logits = branch.decode(torch.cat([feat, feat.detach()], 0))
    return image[:len(feat)], logits[len(feat):]


def openloop_losses(target: Tensor, endo: Tensor, exo: Tensor, endo_logits: Tensor,
                    exo_logits: Tensor, mixer: Mixer,
                    valid: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """``(wm/openloop_recon, wm/openloop_mask, mean of m̃)`` over the valid frames.

    Args:
        target: the real frames ``o_t`` ``[B, T', 3, S, S]``.
        endo, exo: the predicted images ``ô⁺ₖ``, ``ô⁻ₖ``; endo_logits, exo_logits: the
            decoders' mask logits of the predictions; all ``[B, T', 3, S, S]``.
        mixer: the mask from the two decoders' mask logits (the separated model's
            ``MaskMixer``).
        valid: ``[B, T']`` bool.
    """
    mask = mixer(endo_logits, exo_logits)
    recon = gaussian_nll(target, mix_images(endo, exo, mask), 3)
    area = mask.float().flatten(-3)
    weight = valid.float()
    count = weight.sum().clamp(min=1.0)
    return ((recon * weight).sum() / count, (area.sum(-1) * weight).sum() / count,
            (area.mean(-1) * weight).sum().detach() / count)


def openloop_terms(endo: Branch, exo: Branch, mixer: Mixer, endo_post: State,
                   exo_post: State, image: Tensor, action: Tensor, is_first: Tensor,
                   steps: int) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`openloop_losses` of the batch's frames ``image [B, T, 3, S, S]`` predicted
    ``k = steps`` steps ahead (:func:`open_loop_priors`)."""
    endo_state, exo_state, valid = open_loop_priors(endo, exo, endo_post, exo_post, action,
                                                    is_first, steps)
    endo_image, endo_logits = decode_prediction(endo, endo_state.feat())
    exo_image, exo_logits = decode_prediction(exo, exo_state.feat())
    return openloop_losses(image[:, steps:], endo_image, exo_image, endo_logits, exo_logits,
                           mixer, valid)
