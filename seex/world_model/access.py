"""Information access: the exogenous branch predicts the last steps of a sequence blind.

A separation term beyond the paper (``world_model.access_steps``; ``docs/separation.md``), after
Iso-Dream's isolation by information access (Pan et al., NeurIPS 2022). The paper's mixed
reconstruction decodes both branches from their posteriors, which both see the frame, so either
branch can draw what the actions move. Here, on the last ``k`` frames of every training sequence
(``world_model.access_steps``) the exogenous branch sees no frame: its prior is rolled ``k``
steps open-loop from its posterior at ``T - k - 1`` (without actions, as always) and decoded,
and the mixed reconstruction of those frames is::

    ô_t = m̃_t ⊙ sg(ô⁺_t) + (1 - m̃_t) ⊙ ô⁻_t(prior),   m̃_t = M(l⁺_t, l⁻_t(prior))

with the endo image and mask logits from the endo posterior (which sees the frame) and the exo
image and mask logits from the exo prediction. The exo branch can draw there only what it can
predict from its own past, so it cannot place what the actions decide (the agent's next
position), and the mask is trained to hand those pixels to the endo image. ``sg(ô⁺)``: on these
frames the term trains the exo dynamics, both decoders' mask channels and the mixer (and, through
the rollout, the exo posterior it starts from), never the endo branch's image: the endo branch
learns its images from the other frames, as in the paper.

With ``world_model.access_endo_grad`` the blind frames' reconstruction uses ``ô⁺`` without the
gradient stop, so it also trains the endo branch, the only one that sees those frames, to draw
what the exo prediction cannot (an unpredictable video as well as the agent: the zero-action
control does not fail by construction).

The term replaces ``wm/recon`` on those frames (``wm/recon`` stays the mean over all ``B · T``
frames, so its scale is unchanged), except in the rows whose last ``k + 1`` frames contain an
episode start: there the rollout would cross the start, and those frames keep the paper's mixed
reconstruction. Exo-Rec (``wm/exo_rec``) stays on the exo posterior on every frame (the paper's
term). The term is on from the first update, not on the separation schedule: which branch takes
the agent is decided within the first ~75 updates (docs/separation.md), long before Exo-Rec
ramps in.

With the contingency term's mask label on as well (``ablation=contingency``,
:mod:`seex.world_model.contingency`), the label trains the mask that mixed each frame: on the
blind frames of the valid rows that is ``m̃``, whose exo logits come from the exo prediction,
which cannot know where the actions put the agent, so there only the endo branch can place the
labelled mask (:func:`access_image_losses` returns the exo mask logits it mixed with).

Under ``world_model.zero_actions`` nothing changes here (the exo branch has no action anyway):
the endo posterior still sees the frame, so this term alone cannot tell the actions from any
other unpredictable motion, and its zero-action control is not expected to fail
(docs/separation.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor

from seex.nets.distributions import gaussian_nll
from seex.nets.mix import mix_images
from seex.types import State
from seex.world_model.exclusive import check_length
from seex.world_model.openloop import Mixer

if TYPE_CHECKING:
    from seex.world_model.branch import Branch

TERM = "world_model.access_steps"


def blind_prior(exo: Branch, post: State, is_first: Tensor, steps: int) -> tuple[State, Tensor]:
    """The exo prior rolled ``k`` steps open-loop from its posterior at ``T - k - 1``.

    Args:
        exo: the exogenous branch.
        post: its posteriors ``[B, T]`` (not detached: the rollout trains the start too).
        is_first: ``[B, T]``.
        steps: ``k``.

    Returns:
        ``(prior [B, k], valid [B])``: entry ``j`` predicts frame ``T - k + j``; ``valid`` is
        false for the rows whose frames ``T - k … T - 1`` hold an episode start.
    """
    length = post.batch_shape[1]
    check_length(length, steps, TERM, "blind steps")
    state = post.map(lambda x: x[:, length - steps - 1])
    found = []
    for _ in range(steps):
        state = exo.rssm.img_step(state, None)
        found.append(state)
    return State.stack(found, 1), ~is_first[:, length - steps:].any(-1)


def access_tail_losses(target: Tensor, endo: Tensor, exo: Tensor, endo_logits: Tensor,
                       exo_logits: Tensor, blind: Tensor, blind_logits: Tensor,
                       mixer: Mixer, valid: Tensor, endo_grad: bool = False
                       ) -> tuple[Tensor, Tensor, Tensor]:
    """The last ``k`` frames' mixed reconstruction, per frame ``[B, k]``, and its blind mask.

    Args:
        target: the frames ``[B, k, 3, 64, 64]``.
        endo, exo: the posteriors' images; endo_logits, exo_logits: their mask logits.
        blind, blind_logits: the exo prediction's image and mask logits.
        mixer: the mask-mixing model.
        valid: ``[B]`` (the rows that use the blind prediction).
        endo_grad: train the endo image from the blind frames too (no ``sg``).

    Returns:
        ``(recon [B, k], blind_recon [B, k] (no gradient), blind mask m̃ [B, k, 3, 64, 64]
        (no gradient))``: ``recon`` is the blind reconstruction in the valid rows and the
        paper's mixed one elsewhere.
    """
    seen = gaussian_nll(target, mix_images(endo, exo, mixer(endo_logits, exo_logits)), 3)
    mask = mixer(endo_logits, blind_logits)
    unseen = gaussian_nll(target, mix_images(endo if endo_grad else endo.detach(), blind, mask),
                          3)
    recon = torch.where(valid[:, None], unseen, seen)
    return recon, unseen.detach(), mask.detach()


def access_image_losses(target: Tensor, endo: Tensor, exo: Tensor, endo_logits: Tensor,
                        exo_logits: Tensor, mixer: Mixer, exo_branch: Branch,
                        exo_post: State, is_first: Tensor, steps: int, mixed_losses,
                        endo_grad: bool = False
                        ) -> tuple[Tensor, Tensor, Tensor, Tensor, dict[str, Tensor]]:
    """``(wm/recon, wm/exo_rec, posterior mask, mixed exo logits, metrics)`` with the last
    ``k`` frames blind.

    The first ``T - k`` frames go through ``mixed_losses`` (the separated model's
    ``mixed_image_losses``: ``(recon, exo_rec, mask)`` means over their frames); the last
    ``k`` through :func:`access_tail_losses`; both losses are then the mean over all frames.
    Metrics: ``wm/access_recon`` (the blind reconstruction's mean over the valid rows' last
    frames), ``wm/access_mask_mean`` (m̃'s mean there) and ``wm/access_rows`` (the valid
    rows' share). The mixed exo logits ``[B, T, 3, 64, 64]`` are the exo mask logits each
    frame's reconstruction was mixed with: the exo prediction's on the valid rows' last ``k``
    frames, the posterior's elsewhere (what the contingency label trains, with the endo
    logits, when it is on).

    Args:
        target: ``o`` ``[B, T, 3, 64, 64]``; endo, exo, endo_logits, exo_logits: the decoder
            outputs on the posteriors, the same shape.
        mixer: the mask-mixing model.
        exo_branch, exo_post: the exogenous branch and its posteriors ``[B, T]``.
        is_first: ``[B, T]``.
        steps: ``k``.
        mixed_losses: ``(target, endo, exo, endo_logits, exo_logits, mixer) → (recon,
            exo_rec, mask)``.
        endo_grad: ``world_model.access_endo_grad`` (:func:`access_tail_losses`).
    """
    length = target.shape[1]
    prior, valid = blind_prior(exo_branch, exo_post, is_first, steps)
    blind, blind_logits = exo_branch.decode(prior.feat())
    head = slice(None, length - steps)
    tail = slice(length - steps, None)
    recon, exo_rec, mask = mixed_losses(target[:, head], endo[:, head], exo[:, head],
                                        endo_logits[:, head], exo_logits[:, head], mixer)
    tail_recon, unseen, blind_mask = access_tail_losses(
        target[:, tail], endo[:, tail], exo[:, tail], endo_logits[:, tail],
        exo_logits[:, tail], blind, blind_logits, mixer, valid, endo_grad)
    tail_exo_rec = gaussian_nll(target[:, tail], exo[:, tail], 3)
    share = (length - steps) / length
    with torch.no_grad():
        tail_mask = mixer(endo_logits[:, tail], exo_logits[:, tail])
    weight = valid.float()[:, None]
    count = (weight.sum() * steps).clamp(min=1.0)
    metrics = {"wm/access_recon": (unseen * weight).sum() / count,
               "wm/access_mask_mean": (blind_mask.flatten(2).mean(-1) * weight).sum() / count,
               "wm/access_rows": valid.float().mean()}
    used = torch.where(valid[:, None, None, None, None], blind_logits, exo_logits[:, tail])
    return (share * recon + (1 - share) * tail_recon.mean(),
            share * exo_rec + (1 - share) * tail_exo_rec.mean(),
            torch.cat([mask, tail_mask], 1), torch.cat([exo_logits[:, head], used], 1),
            metrics)
