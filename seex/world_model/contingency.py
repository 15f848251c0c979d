"""Contingency separation: a per-pixel target of what the actions move, learned from the frames.

A separation term beyond the paper (``ablation=contingency``; ``docs/separation.md``), after the
contingent regions of Bellemare et al. (2012) and Choi et al. (ICLR 2019). A small fully
convolutional head ``g`` (3 convs 3×3, width 32, ELU; receptive field 7 px) reads the frame and
its change, ``[o_t, o_t - o_{t-1}]``, and predicts at every pixel ``p`` a Gaussian over the
action that led to the frame, ``N(a_{t-1}; μ_p, σ_p)`` per action dimension:

* ``wm/contingency`` — its negative log-likelihood, averaged over the pixels and the
  transitions inside episodes (summed over action dimensions). Its inputs are data, so only
  ``g`` learns from it, and ``g``'s outputs reach the rest of the model only through the target
  below, which carries no gradient.
* ``wm/contingency_mask`` — the final mask of frame ``t`` is trained towards ``y_p = 1[c_p > τ_c]``
  on the pixels that changed between the frames (``max_c |o_t - o_{t-1}| > δ``) and nowhere else:
  ``Σ_{changed p} Σ_c BCE(m_{p,c}, y_p)`` per frame, averaged over the transitions. Summed, not
  averaged, over the channels: the reconstruction's pull on one channel's mask logit is
  ``(o - ô)(ô⁺ - ô⁻) m(1 - m)``, at most ``1 · 1 · ¼ = ¼`` while the images and both decoders'
  outputs lie in [-½, ½] (the decoders are not bounded: an output outside that range can pull
  harder), the BCE's is ``scale · |m - y|``, so at scale 1 the label wins on every pixel where
  the mask is on the wrong side of ½ under that assumption. On the pixels that did not change
  the reconstruction alone decides (the decoders carry the label over a disc's uniform
  interior).

  The term is gated (``wm/contingency_gate``, no gradient, as ``wm/mask_action`` is gated on the
  actions' information): an untrained ``g`` scores below ``τ_c`` everywhere, so its label is 0
  on every changed pixel and, from update 0, would drive the mask to 0 before ``g`` knows
  anything. The gate reads ``g``'s information on the batch (``wm/contingency_information``):
  the batch marginal's NLL ``Σ_d ½ ln(2πe σ̄²_d)`` minus ``g``'s NLL (``wm/contingency``), nats
  per pixel (per transition for the mixture head below); the term is off below half of
  ``world_model.contingency_gate``, fully on from it, linear between (always on at 0).

Two options for what the label trains (``world_model.contingency_label``,
``world_model.contingency_consistency_scale``), beyond the first version above:

* ``"noisy_or"`` — a changed pixel with a high score is agent at ``t - 1`` *or* at ``t``: when
  a disc moves, the trailing crescent (agent at ``t - 1``, background at ``t``) changes as much
  as the leading one, so ``BCE(m_t, y)`` labels background at ``t`` as agent there. The noisy-OR
  label trains the union of the two frames' masks instead,
  ``BCE(1 - (1 - m_{t-1})(1 - m_t), y)`` (:func:`noisy_or_loss`), which the true masks of a
  moving disc satisfy on both crescents (``"current"``, the default: ``BCE(m_t, y)``).
* ``wm/contingency_consistency`` — on the pixels that did *not* change (inside episodes), the
  final mask's logit of frame ``t`` is pulled towards that of ``t - 1`` and back,
  ``Σ_{unchanged p} Σ_c ½ (l_t - l_{t-1})²`` per frame, averaged over the pairs
  (:func:`consistency_loss`): a disc's unchanged interior was a labelled edge at some earlier
  frame, and the consistency carries that label over in time. Its gradient reaches the mask
  path only; not gated (it has no label to wait for). 0 = off.

The pixel head's score ``c_p`` (nats, summed over the action dimensions whose batch variance
``σ̄²_d`` exceeds :data:`MIN_VARIANCE`; 0 where none does) is one of:

* ``"expected"`` — ``½ ln(σ̄²_d / σ²_{p,d})``: how much narrower ``g``'s prediction is at the
  pixel than the batch's spread of the actions (the information ``g`` expects to have there);
  ≈ 0 where ``g`` regresses to the batch mean because the pixel says nothing about the action.
* ``"pointwise"`` — ``ln N(a_d; μ_{p,d}, σ_{p,d}) - ln N(a_d; ā_d, σ̄_d)``: the same for the
  action actually taken (its pointwise mutual information with the pixel's view). The
  difference matters where two things look alike within the receptive field: ``g`` then
  predicts the same distribution at both, so the expected score is the same at both, but only
  at the one the actions moved does the prediction fit the action taken (positive on average);
  at the other it is on average ≤ 0.

The mixture head (``world_model.contingency_head="mixture"``; the default ``"pixel"`` is the
head above), after the attentive dynamics model of Choi et al. (2019). The pixel head trains
every pixel's Gaussian on its own: a look-alike that looks like the agent within the 7 px of the
receptive field gets the agent's prediction, and ``g``'s information averaged over the image is
small even where a few pixels know the action well (too small to open the gate). The mixture
head's ``g`` also outputs one attention logit ``w_p`` per pixel (a ``2A + 1``-th channel of the
same final conv), ``α = softmax(w)`` over the ``H · W`` pixels of the frame, and the action's
likelihood is global, one per transition: the mixture of the pixels' Gaussians,
``p(a | o_t, o_{t-1}) = Σ_p α_p Π_d N(a_d; μ_{p,d}, σ_{p,d})``, computed as a logsumexp in
fp32 (:func:`mixture_nll`). ``wm/contingency`` is ``-ln p(a)``, nats per transition averaged
over the pairs inside episodes; only ``g`` learns from it (its inputs are detached, as above),
and the pixels compete for the action: ``g`` gains by attending where the action can be read.
Its score (:func:`mixture_score`) is a pixel's share of the transition against a uniform share,
``c_p = ln(H · W · s_p)`` nats:

* ``"pointwise"`` (what ``ablation=contingency`` sets): ``s = r``, the posterior responsibility
  ``r_p = α_p N(a; μ_p, σ_p) / p(a)`` of the pixel for the action taken (over the action
  dimensions that vary, ``Σ_p r_p = 1``).
* ``"expected"``: ``s = α``, the attention alone.

The responsibility and not ``α``, for the reason the pixel head's pointwise score exists: ``α``
is computed from the view alone (the frame and its change), so at a look-alike whose view
matches the agent's, ``α`` is as high as at the agent, whichever of the two the actions moved.
The responsibility also asks whether the pixel's prediction fits the action that was taken: the
look-alike's own motion predicts an action that is not the one taken, its component explains
``a`` worse than the agent's, and its share of the posterior falls. The label is
:meth:`Contingency.label` of ``c`` on the changed pixels, as for the pixel head. The gate reads
the information per transition, ``marginal_nll(σ̄²) - (-ln p(a))``
(``wm/contingency_information``), no longer per pixel: ``world_model.contingency_gate`` keeps
its meaning (fully on from it, off below half of it) in the head's unit.

``world_model.contingency_prewarm`` trains ``g`` alone on the seed frames before the first
world-model update (:meth:`Contingency.prewarm`; the run calls it through the agent's
``prewarm``).

Under ``world_model.zero_actions`` ``g`` is shown zeros (the caller routes the actions, as for
the inverse head): the batch variance is then 0, ``c ≡ 0`` and the target is 0 everywhere.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from seex.errors import SeexError
from seex.world_model.config import CONTINGENCY_HEADS as HEADS
from seex.world_model.config import CONTINGENCY_LABELS as LABELS
from seex.world_model.config import CONTINGENCY_SCORES as SCORES
from seex.world_model.exclusive import gate

#: Range of ``g``'s log standard deviation (a smooth squashing of its output into it).
LOG_STD_RANGE = (-5.0, 1.0)
#: Action dimensions whose batch variance is below this carry no information (``c = 0``).
MIN_VARIANCE = 1e-6


class ContingencyHead(nn.Module):
    """``g``: ``[o_t, o_t - o_{t-1}]`` ``[N, 6, H, W]`` → per-pixel ``(μ, ln σ)`` ``[N, A, H, W]``
    and, with ``attention``, the attention logits ``w`` ``[N, H, W]`` of the mixture head.

    Args:
        action_size: ``A``.
        width: channels of the two hidden convs.
        attention: one more output channel, ``w`` (the final conv has ``2A + 1`` channels; its
            ``w`` channel starts at 0, so ``α`` starts uniform). Without it the head is the
            pixel head, parameter for parameter.
    """

    def __init__(self, action_size: int, width: int = 32, attention: bool = False):
        super().__init__()
        self.action_size, self.attention = action_size, attention
        self.net = nn.Sequential(nn.Conv2d(6, width, 3, padding=1), nn.ELU(),
                                 nn.Conv2d(width, width, 3, padding=1), nn.ELU(),
                                 nn.Conv2d(width, 2 * action_size + int(attention), 3,
                                           padding=1))
        with torch.no_grad():  # start at σ = ½, near the spread of uniform actions on
            low, high = LOG_STD_RANGE  # [-1, 1] (1/√3 ≈ 0.58): not overconfident
            start = math.log(0.5)
            last = self.net[-1]
            last.bias[action_size:2 * action_size] = math.log((start - low) / (high - start))
            if attention:
                last.weight[2 * action_size:] = 0.0
                last.bias[2 * action_size:] = 0.0

    def forward(self, image: Tensor, previous: Tensor) -> tuple[Tensor, ...]:
        """Frames ``o_t`` and ``o_{t-1}`` ``[..., 3, H, W]`` → ``(mean, log_std)``
        ``[..., A, H, W]``, and ``w`` ``[..., H, W]`` after them with ``attention`` (fp32)."""
        lead = image.shape[:-3]
        inputs = torch.cat([image, image - previous], -3).flatten(0, -4)
        out = self.net(inputs).float().unflatten(0, lead)
        mean, raw, *logit = out.split(self.action_size, -3)
        low, high = LOG_STD_RANGE
        log_std = low + (high - low) * torch.sigmoid(raw)
        return (mean, log_std, logit[0][..., 0, :, :]) if self.attention else (mean, log_std)


def transitions(image: Tensor, action: Tensor, is_first: Tensor) -> tuple[Tensor, Tensor,
                                                                         Tensor, Tensor]:
    """The frame pairs ``g`` reads: ``(o_t, o_{t-1}, a_{t-1}, inside)`` for ``t = 1 … T - 1``.

    Args:
        image: ``[B, T, 3, H, W]``; action: ``[B, T, A]`` (``action[:, t] = a_{t-1}``);
        is_first: ``[B, T]``.

    Returns:
        ``[B, T-1, 3, H, W]`` twice, ``[B, T-1, A]`` and ``[B, T-1]`` float (1 where the pair
        lies inside one episode).
    """
    return image[:, 1:], image[:, :-1], action[:, 1:].float(), (~is_first[:, 1:]).float()


def action_spread(action: Tensor, inside: Tensor) -> tuple[Tensor, Tensor]:
    """Batch mean ``ā`` and variance ``σ̄²`` of the actions ``[B, T', A]`` over the pairs inside
    episodes (``inside [B, T']``): two ``[A]`` tensors."""
    weight = inside[..., None]
    count = weight.sum((0, 1)).clamp(min=1.0)
    mean = (action * weight).sum((0, 1)) / count
    variance = ((action - mean).square() * weight).sum((0, 1)) / count
    return mean, variance


def log_normal(x: Tensor, mean: Tensor, log_std: Tensor) -> Tensor:
    """``ln N(x; mean, exp(log_std))``, elementwise (broadcasting)."""
    return (-0.5 * ((x - mean) * torch.exp(-log_std)).square() - log_std
            - 0.5 * math.log(2 * math.pi))


def head_nll(mean: Tensor, log_std: Tensor, action: Tensor, inside: Tensor) -> Tensor:
    """``wm/contingency``: ``-ln N(a; μ_p, σ_p)`` summed over ``A``, averaged over pixels and
    the pairs inside episodes. ``mean``/``log_std`` ``[B, T', A, H, W]``, ``action
    [B, T', A]``, ``inside [B, T']``."""
    nll = -log_normal(action[..., None, None], mean, log_std).sum(-3).mean((-2, -1))
    return (nll * inside).sum() / inside.sum().clamp(min=1.0)


def marginal_nll(variance: Tensor) -> Tensor:
    """``Σ_d ½ ln(2πe σ̄²_d)``: the NLL of the actions under the batch marginal ``N(ā, σ̄)``
    (``variance [A]``, clamped at :data:`MIN_VARIANCE`), the NLL a ``g`` that reads nothing
    from the pixels reaches at best."""
    return 0.5 * torch.log(2 * math.pi * math.e * variance.clamp(min=MIN_VARIANCE)).sum()


def score(mean: Tensor, log_std: Tensor, action: Tensor, inside: Tensor,
          kind: str = "expected", spread: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """The per-pixel contingency score ``c`` (module docstring), in nats: ``[B, T', H, W]``.

    Args:
        mean, log_std: ``g``'s outputs ``[B, T', A, H, W]``.
        action: the actions ``g`` was trained on ``[B, T', A]``.
        inside: ``[B, T']`` (the pairs that define the batch's spread).
        kind: ``"expected"`` or ``"pointwise"``.
        spread: ``(ā, σ̄²)`` ``[A]`` each, to score against another set of actions' spread
            (e.g. pooled over several episodes); default: :func:`action_spread` of
            ``action``.
    """
    average, variance = action_spread(action, inside) if spread is None else spread
    informative = (variance > MIN_VARIANCE).float()[:, None, None]  # [A, 1, 1]
    spread = 0.5 * torch.log(variance.clamp(min=MIN_VARIANCE))[:, None, None]
    if kind == "expected":
        nats = spread - log_std
    elif kind == "pointwise":
        a = action[..., None, None]
        nats = (log_normal(a, mean, log_std)
                - log_normal(a, average[:, None, None], spread))
    else:
        raise SeexError(f"world_model.contingency_score must be one of {SCORES}, got {kind!r}")
    return (nats * informative).sum(-3)


def mixture_log_joint(mean: Tensor, log_std: Tensor, logit: Tensor, action: Tensor,
                      dimensions: Tensor | None = None) -> Tensor:
    """``ln α_p + Σ_d ln N(a_d; μ_{p,d}, σ_{p,d})``, the log of each pixel's component of the
    mixture head's likelihood, ``[B, T', H, W]`` (fp32; ``α`` the softmax of ``logit
    [B, T', H, W]`` over the ``H · W`` pixels of a frame).

    Args:
        mean, log_std: ``[B, T', A, H, W]``; action: ``[B, T', A]``.
        dimensions: ``[A]`` weights of the action dimensions in the sum (default: all 1).
    """
    log_alpha = torch.log_softmax(logit.float().flatten(-2), -1).view_as(logit)
    log_likelihood = log_normal(action.float()[..., None, None], mean.float(), log_std.float())
    if dimensions is not None:
        log_likelihood = log_likelihood * dimensions[:, None, None]
    return log_alpha + log_likelihood.sum(-3)


def mixture_nll(mean: Tensor, log_std: Tensor, logit: Tensor, action: Tensor,
                inside: Tensor) -> Tensor:
    """``wm/contingency`` of the mixture head: ``-ln Σ_p α_p N(a; μ_p, σ_p)`` (a logsumexp
    over the pixels of :func:`mixture_log_joint`), nats per transition, averaged over the pairs
    inside episodes (``inside [B, T']``)."""
    nll = -torch.logsumexp(mixture_log_joint(mean, log_std, logit, action).flatten(-2), -1)
    return (nll * inside).sum() / inside.sum().clamp(min=1.0)


def mixture_score(mean: Tensor, log_std: Tensor, logit: Tensor, action: Tensor,
                  inside: Tensor, kind: str = "expected",
                  spread: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """The mixture head's per-pixel score ``c`` (module docstring), in nats: ``[B, T', H, W]``.

    ``ln(H · W · s_p)``, the pixel's share ``s_p`` of the transition against a uniform share:
    ``s = α`` (``"expected"``, the attention, which does not read the action) or ``s = r``, the
    posterior responsibility ``α_p N(a; μ_p, σ_p) / Σ_q α_q N(a; μ_q, σ_q)`` of the action
    taken (``"pointwise"``; over the action dimensions whose variance in ``spread`` exceeds
    :data:`MIN_VARIANCE`). 0 everywhere when no action dimension varies. Arguments as in
    :func:`score`, with ``logit [B, T', H, W]`` the attention logits.
    """
    variance = (action_spread(action, inside) if spread is None else spread)[1]
    informative = (variance > MIN_VARIANCE).float()
    if kind == "expected":
        share = torch.log_softmax(logit.float().flatten(-2), -1)
    elif kind == "pointwise":
        joint = mixture_log_joint(mean, log_std, logit, action, informative).flatten(-2)
        share = joint - torch.logsumexp(joint, -1, keepdim=True)
    else:
        raise SeexError(f"world_model.contingency_score must be one of {SCORES}, got {kind!r}")
    nats = (share + math.log(share.shape[-1])).view_as(logit)
    return torch.where(informative.any(), nats, torch.zeros_like(nats))


def changed_pixels(image: Tensor, previous: Tensor, threshold: float) -> Tensor:
    """Pixels whose colour changed between two frames: ``max_c |o_t - o_{t-1}| > δ``,
    ``[..., 3, H, W]`` → bool ``[..., H, W]``."""
    return (image.float() - previous.float()).abs().amax(-3) > threshold


def mask_loss(mask_logit: Tensor, target: Tensor, changed: Tensor, inside: Tensor) -> Tensor:
    """``wm/contingency_mask``: ``Σ_{changed p} Σ_c BCE(σ(logit), y_p)`` per frame, averaged
    over the pairs inside episodes.

    Args:
        mask_logit: final mask logits ``[B, T', 3, H, W]``.
        target: ``y`` ``[B, T', H, W]`` in {0, 1}.
        changed: ``[B, T', H, W]`` bool, the pixels that changed.
        inside: ``[B, T']`` float.
    """
    bce = F.binary_cross_entropy_with_logits(
        mask_logit.float(), target[:, :, None].expand_as(mask_logit), reduction="none")
    per_frame = (bce.sum(-3) * changed.float()).flatten(-2).sum(-1)
    return (per_frame * inside).sum() / inside.sum().clamp(min=1.0)


def noisy_or_loss(logit: Tensor, previous: Tensor, target: Tensor, changed: Tensor,
                  inside: Tensor) -> Tensor:
    """``wm/contingency_mask`` with the noisy-OR label: ``Σ_{changed p} Σ_c BCE(u_{p,c}, y_p)``
    per frame, ``u = 1 - (1 - m_{t-1})(1 - m_t)`` the union of the two frames' masks, averaged
    over the pairs inside episodes.

    Computed from the logits (``ln(1 - u) = -softplus(l_{t-1}) - softplus(l_t)``), so that it
    stays finite for saturated masks.

    Args:
        logit: final mask logits of frame ``t`` ``[B, T', 3, H, W]``; previous: of ``t - 1``.
        target, changed, inside: as in :func:`mask_loss`.
    """
    outside = F.softplus(logit.float()) + F.softplus(previous.float())  # -ln(1 - u) > 0
    log_union = torch.log(-torch.expm1(-outside.clamp(min=1e-12)))  # ln u
    y = target[:, :, None]
    bce = y * -log_union + (1 - y) * outside
    per_frame = (bce.sum(-3) * changed.float()).flatten(-2).sum(-1)
    return (per_frame * inside).sum() / inside.sum().clamp(min=1.0)


def consistency_loss(logit: Tensor, previous: Tensor, changed: Tensor,
                     inside: Tensor) -> Tensor:
    """``wm/contingency_consistency``: ``Σ_{unchanged p} Σ_c ½ (l_t - l_{t-1})²`` per frame,
    averaged over the pairs inside episodes (``logit``, ``previous`` ``[B, T', 3, H, W]``,
    ``changed [B, T', H, W]`` bool, ``inside [B, T']``)."""
    gap = 0.5 * (logit.float() - previous.float()).square().sum(-3)
    per_frame = (gap * (~changed).float()).flatten(-2).sum(-1)
    return (per_frame * inside).sum() / inside.sum().clamp(min=1.0)


def subsample(tensors: tuple[Tensor, ...], pairs: int) -> tuple[Tensor, ...]:
    """The same ``pairs`` random pairs of each ``[B, T', ...]`` tensor, as ``[pairs, 1, ...]``
    (a batch of one-pair sequences: the spread, the losses and the metrics average over them
    as over the whole batch's)."""
    lead = tensors[0].shape[:2]
    index = torch.randperm(lead[0] * lead[1], device=tensors[0].device)[:pairs]
    return tuple(t.flatten(0, 1)[index].unsqueeze(1) for t in tensors)


class Contingency(nn.Module):
    """The contingency term: ``g`` and its two losses (module docstring).

    Args:
        action_size: ``A``.
        width: ``g``'s hidden channels.
        head_scale: weight of ``wm/contingency``.
        mask_scale: weight of ``wm/contingency_mask`` (0: ``g`` learns, the mask is left alone).
        threshold: ``τ_c`` in nats.
        change: ``δ``, the colour change that makes a pixel "changed" (images in [-½, ½]).
        kind: the score, ``"expected"`` or ``"pointwise"``.
        gate_nats: ``g``'s information over the batch marginal from which the mask term is
            fully on (nats per pixel for the pixel head, per transition for the mixture
            head); off below half of it (0: always on).
        pairs: frame pairs of the batch, drawn at random each update, that ``g`` and the mask
            term see (0: all ``B · (T - 1)``); ``g``'s convolutions at full resolution cost
            almost all of the term's time, in proportion to the pairs.
        label: what the label trains, ``"current"`` (``m_t``) or ``"noisy_or"`` (the union of
            ``m_{t-1}`` and ``m_t``).
        consistency_scale: weight of ``wm/contingency_consistency`` (0: off).
        head: ``"pixel"`` (each pixel's Gaussian on its own) or ``"mixture"`` (the attention
            mixture of the pixels' Gaussians, one likelihood per transition).
    """

    def __init__(self, action_size: int, width: int, head_scale: float, mask_scale: float,
                 threshold: float, change: float, kind: str, gate_nats: float = 0.0,
                 pairs: int = 0, label: str = "current", consistency_scale: float = 0.0,
                 head: str = "pixel"):
        super().__init__()
        for name, value, choices in (("score", kind, SCORES), ("label", label, LABELS),
                                     ("head", head, HEADS)):
            if value not in choices:
                raise SeexError(f"world_model.contingency_{name} must be one of {choices}, "
                                f"got {value!r}")
        self.head = ContingencyHead(action_size, width, attention=head == "mixture")
        self.head_scale, self.mask_scale = head_scale, mask_scale
        self.threshold, self.change, self.kind = threshold, change, kind
        self.gate_nats, self.pairs = gate_nats, pairs
        self.label_kind, self.consistency_scale = label, consistency_scale
        self.head_kind = head

    def nll(self, outputs: tuple[Tensor, ...], taken: Tensor, inside: Tensor) -> Tensor:
        """``wm/contingency`` of the head's ``outputs`` (:class:`ContingencyHead`): nats per
        pixel (:func:`head_nll`) or per transition (:func:`mixture_nll`)."""
        loss = mixture_nll if self.head_kind == "mixture" else head_nll
        return loss(*outputs, taken, inside)

    def score(self, outputs: tuple[Tensor, ...], taken: Tensor, inside: Tensor,
              kind: str | None = None, spread: tuple[Tensor, Tensor] | None = None) -> Tensor:
        """The score ``c`` ``[B, T', H, W]`` of the head's ``outputs``: :func:`score` or
        :func:`mixture_score` (``kind`` default: the term's own)."""
        scorer = mixture_score if self.head_kind == "mixture" else score
        return scorer(*outputs, taken, inside, self.kind if kind is None else kind, spread)

    def label(self, c: Tensor, variance: Tensor) -> Tensor:
        """``y = 1[c > τ_c]`` ``[B, T', H, W]`` float, and 0 everywhere when no action
        dimension varies (``variance [A]``, the spread ``c`` was scored against: the
        zero-action control), whatever ``τ_c``."""
        return ((c > self.threshold) & (variance > MIN_VARIANCE).any()).float()

    def target(self, image: Tensor, action: Tensor, is_first: Tensor
               ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """``(nll, information, c, y, changed)`` of the pairs ``t = 1 … T - 1``: ``g``'s loss
        (with gradient into ``g`` only), its information over the batch marginal (nats per
        pixel, or per transition for the mixture head; no gradient), the score ``c`` and its
        :meth:`label` ``y`` (no gradient) ``[B, T-1, H, W]`` and the changed pixels.

        Args:
            image: ``[B, T, 3, H, W]``.
            action: ``[B, T, A]``, the actions the world model sees.
            is_first: ``[B, T]``.
        """
        return self.pair_target(*transitions(image, action, is_first))

    def pair_target(self, now: Tensor, before: Tensor, taken: Tensor, inside: Tensor
                    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """:meth:`target` of the pairs ``(o_t, o_{t-1}, a_{t-1}, inside)`` of
        :func:`transitions`."""
        outputs = self.head(now.detach(), before.detach())
        nll = self.nll(outputs, taken, inside)
        with torch.no_grad():
            spread = action_spread(taken, inside)
            information = marginal_nll(spread[1]) - nll
            c = self.score(outputs, taken, inside, spread=spread)
            y = self.label(c, spread[1])
        return nll, information, c, y, changed_pixels(now, before, self.change)

    def prewarm(self, sample: Callable[[], tuple[Tensor, Tensor, Tensor]], steps: int,
                lr: float) -> dict[str, float]:
        """Train ``g`` alone for ``steps`` steps (Adam at ``lr``, its own optimiser) on the
        batches ``sample()`` draws, ``(image [B, T, 3, H, W], action [B, T, A], is_first
        [B, T])`` with the actions the world model sees: what the run does on the seed frames
        before the first world-model update (``world_model.contingency_prewarm``), so that the
        label exists when the split between the branches is decided. Returns ``g``'s last NLL
        and information over the batch marginal (``wm/contingency_prewarm``,
        ``wm/contingency_prewarm_information``)."""
        optimiser = torch.optim.Adam(self.head.parameters(), lr=lr)
        nll, information = torch.tensor(float("nan")), torch.tensor(float("nan"))
        for _ in range(steps):
            image, action, is_first = sample()
            losses, _, metrics = self.losses(image, action, is_first, None)
            nll, information = losses["wm/contingency"], metrics["wm/contingency_information"]
            optimiser.zero_grad(set_to_none=True)
            nll.backward()
            optimiser.step()
        return {"wm/contingency_prewarm": float(nll.detach()),
                "wm/contingency_prewarm_information": float(information)}

    def losses(self, image: Tensor, action: Tensor, is_first: Tensor, mask_logit: Tensor | None
               ) -> tuple[dict[str, Tensor], dict[str, float], dict[str, Tensor]]:
        """``(losses, scales, metrics)``: ``wm/contingency`` and, given the final mask's logits
        of frames ``0 … T - 1`` ``[B, T, 3, H, W]``, ``wm/contingency_mask`` at its gated
        scale (and ``wm/contingency_consistency`` when it is on); metrics: ``g``'s
        information over the marginal, the gate, the share of pixels that changed and the
        share of those labelled 1."""
        now, before, taken, inside = transitions(image, action, is_first)
        logits = () if mask_logit is None else (mask_logit[:, 1:], mask_logit[:, :-1])
        if 0 < self.pairs < inside.numel():
            now, before, taken, inside, *logits = subsample(
                (now, before, taken, inside, *logits), self.pairs)
        nll, information, c, y, changed = self.pair_target(now, before, taken, inside)
        moved = changed.float() * inside[..., None, None]
        on = gate(float(information), self.gate_nats)
        metrics = {"wm/contingency_changed": moved.mean(),
                   "wm/contingency_target": (y * moved).sum() / moved.sum().clamp(min=1.0),
                   "wm/contingency_information": information,
                   "wm/contingency_gate": torch.tensor(on)}
        losses, scales = {"wm/contingency": nll}, {"wm/contingency": self.head_scale}
        if logits:
            logit, previous = logits
            losses["wm/contingency_mask"] = (
                noisy_or_loss(logit, previous, y, changed, inside)
                if self.label_kind == "noisy_or" else mask_loss(logit, y, changed, inside))
            scales["wm/contingency_mask"] = self.mask_scale * on
            if self.consistency_scale > 0:
                losses["wm/contingency_consistency"] = consistency_loss(
                    logit, previous, changed, inside)
                scales["wm/contingency_consistency"] = self.consistency_scale
        return losses, scales, metrics
