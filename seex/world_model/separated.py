"""SeeX's separated world model (paper §4.1, Appendix D.1).

Two :class:`Branch` instances of the same class:

* ``endo``: ``h⁺_t = E⁺(o_t)``, prior ``q(s⁺_t | s⁺_{t-1}, a_{t-1})``, posterior
  ``p(s⁺_t | s⁺_{t-1}, a_{t-1}, h⁺_t)``, decoder ``(ô⁺_t, m⁺_t) = D⁺(s⁺_t)``;
* ``exo``: the same without the action, ``q(s⁻_t | s⁻_{t-1})``, ``(ô⁻_t, m⁻_t) = D⁻(s⁻_t)``.

Mask mixing: a 1×1 conv over the six mask-logit channels ``[m⁺, m⁻]`` gives the final
3-channel mask ``m ∈ [0, 1]`` and ``ô_t = m ⊙ ô⁺_t + (1 - m) ⊙ ô⁻_t``.

The paper does not name the squashing of ``m``. ``mask_squash="sigmoid"`` (TIA, SeMAIL) applies a
sigmoid to the conv's 3 outputs; ``"softmax"`` (Iso-Dream) gives the conv 6 outputs, one logit
per branch and channel, and takes the endo share of a softmax over the two branches. Since
``softmax(l⁺, l⁻)₊ = σ(l⁺ - l⁻)`` both describe the same set of functions; they differ only in
parameterisation (see ``bench/separation.py`` for the measured comparison). Default: sigmoid.

Loss (eq. 8–10, per step, averaged over ``[B, T]``)::

    wm/recon    -ln N(o_t; ô_t, 1)                    (mixed image)
    wm/exo_rec  -ln N(o_t; ô⁻_t, 1)    weight α       (Exo-Rec: the exo decoder alone)
    wm/endo/kl  KL(post⁺ ‖ prior⁺)                     balanced, free nats
    wm/exo/kl   KL(post⁻ ‖ prior⁻)                     balanced, free nats (no action)
    wm/reward   -ln N(r_t; r̂(s⁺_t), 1)                only when a reward is learned

α may start at 0 and ramp up (``separation_delay``, ``separation_ramp``): Exo-Rec from the first
update lets the exogenous branch explain the whole image before the endogenous one has learned
anything, and the mask then has no reason to pick the endogenous branch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from seex.nets.distributions import gaussian_nll
from seex.nets.mix import (
    MIX_CHUNK,
    at_least_fp32,
    mix_images,
    mix_logits,
    sigmoid_mix_losses,
)
from seex.types import Observed, check_shape
from seex.world_model.access import access_image_losses
from seex.world_model.base import WorldModel
from seex.world_model.branch import Branch
from seex.world_model.contingency import Contingency
from seex.world_model.exclusive import (
    ExoAdversary,
    action_dependence,
    action_nats,
    gate,
    mask_action_loss,
)
from seex.world_model.inverse_steps import TERM as INVERSE_STEPS
from seex.world_model.inverse_steps import InverseSteps
from seex.world_model.openloop import openloop_terms

if TYPE_CHECKING:
    from seex.world_model.config import WorldModelConfig
    from seex.world_model.data import Batch


class MaskMixer(nn.Module):
    """The mask-mixing model ``m = M(m⁺, m⁻)``: a 1×1 conv and a squashing into [0, 1].

    Args:
        squash: ``"sigmoid"`` or ``"softmax"`` (see the module docstring).
    """

    def __init__(self, squash: str = "sigmoid"):
        super().__init__()
        if squash not in ("sigmoid", "softmax"):
            raise ValueError(f"mask squash must be 'sigmoid' or 'softmax', got {squash!r}")
        self.squash = squash
        self.conv = nn.Conv2d(6, 3 if squash == "sigmoid" else 6, kernel_size=1)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Start from the symmetric mix ``m = σ(m⁺ - m⁻)`` per channel, bias 0 (so m = ½ where
        both branches agree): a random start favours one branch everywhere, and the favoured
        branch, getting the larger share of the reconstruction gradient, takes the whole image
        (measured: with PyTorch's default init the mask fell to 0 within 100 updates)."""
        with torch.no_grad():
            self.conv.weight.zero_()
            self.conv.bias.zero_()
            eye = torch.eye(3)
            if self.squash == "sigmoid":
                self.conv.weight[:, :3, 0, 0] = eye
                self.conv.weight[:, 3:, 0, 0] = -eye
            else:  # endo logits from endo channels, exo logits from exo channels
                self.conv.weight[:3, :3, 0, 0] = eye
                self.conv.weight[3:, 3:, 0, 0] = eye

    def logit(self, endo: Tensor, exo: Tensor) -> Tensor:
        """The final mask before its squashing, ``m = σ(logit)`` (for ``softmax`` the endo
        logit minus the exo one): ``[..., 3, S, S]`` × 2 → ``[..., 3, S, S]``."""
        logits = mix_logits(endo, exo, self.conv.weight.flatten(1), self.conv.bias)
        if self.squash == "sigmoid":
            return logits
        pairs = logits.unflatten(-3, (2, 3))
        return pairs.select(-4, 0) - pairs.select(-4, 1)

    def forward(self, endo: Tensor, exo: Tensor) -> Tensor:
        """Mask logits ``[..., 3, S, S]`` of both branches → final mask ``[..., 3, S, S]``."""
        check_shape("exo mask logits", exo, tuple(endo.shape))
        logits = mix_logits(endo, exo, self.conv.weight.flatten(1), self.conv.bias)
        if self.squash == "sigmoid":
            return torch.sigmoid(logits)
        pairs = logits.unflatten(-3, (2, 3))
        return pairs.softmax(-4).select(-4, 0)


def autograd_image_losses(target: Tensor, endo: Tensor, exo: Tensor, endo_logits: Tensor,
                          exo_logits: Tensor, mixer: MaskMixer) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`mixed_image_losses` as plain autograd ops (the softmax mixer's path, and the
    reference ``bench/mix.py`` times the fused function against)."""
    mask = mixer(endo_logits, exo_logits)
    recon = mix_images(endo, exo, mask)
    return (gaussian_nll(target, recon, 3).mean(),
            gaussian_nll(target, at_least_fp32(exo), 3).mean(), mask.detach())


def mixed_image_losses(target: Tensor, endo: Tensor, exo: Tensor, endo_logits: Tensor,
                       exo_logits: Tensor, mixer: MaskMixer,
                       chunk: int = MIX_CHUNK) -> tuple[Tensor, Tensor, Tensor]:
    """Both image terms of SeeX from the decoder outputs.

    Args:
        target: observations ``o`` ``[..., 3, S, S]``.
        endo: endo image ``ô⁺``; exo: exo image ``ô⁻``; endo_logits / exo_logits: the
            branches' mask logits; all ``[..., 3, S, S]``.
        mixer: the mask-mixing model.
        chunk: frames per block of the fused sigmoid mix (:data:`MIX_CHUNK`).

    Returns:
        ``(recon, exo_rec, mask)``: mean over frames of ``-ln N(o; m ⊙ ô⁺ + (1 - m) ⊙ ô⁻, 1)``
        and of ``-ln N(o; ô⁻, 1)`` (without constants), and the mask ``m`` (no gradient). The
        sigmoid mixer is one fused function computed block by block over the frames (same
        values and gradients as autograd's, ``tests/test_world_model.py``): both losses are
        sums of squares, so their gradients per unit of upstream gradient are known in the
        forward pass, where every intermediate is at hand in cache; the backward pass only
        scales them.
    """
    if mixer.squash == "sigmoid":
        return sigmoid_mix_losses(target, endo, exo, endo_logits, exo_logits,
                                  mixer.conv.weight.flatten(1), mixer.conv.bias, chunk)
    return autograd_image_losses(target, endo, exo, endo_logits, exo_logits, mixer)


def separation_schedule(update: int, delay: int, ramp: int) -> float:
    """Fraction in [0, 1] of the separation pressures at an update: 0 for ``delay`` updates,
    then a linear ramp over ``ramp`` updates (1 at once if ``ramp`` is 0)."""
    if update < delay:
        return 0.0
    if ramp <= 0:
        return 1.0
    return min(1.0, (update - delay + 1) / ramp)


class SeparatedWorldModel(WorldModel):
    """SeeX's world model: branches ``endo`` (with actions) and ``exo`` (action-free).

    Args:
        config: world-model sizes and loss weights.
        action_size: ``A``.
        alpha: the Exo-Rec weight α (after its schedule).
        channels_last: convolutions in channels_last memory format.
    """

    branches = ("endo", "exo")

    def __init__(self, config: WorldModelConfig, action_size: int, alpha: float,
                 channels_last: bool = False):
        super().__init__(config, Branch(config, action_size, mask=True,
                                        channels_last=channels_last))
        self.exo = Branch(config, 0, mask=True, channels_last=channels_last)
        self.mixer = MaskMixer(config.mask_squash)
        self.alpha = alpha
        if config.exo_adversary_scale > 0:  # exclusive separation (seex.world_model.exclusive)
            self.adversary = ExoAdversary(self.exo.feat_size, action_size,
                                          config.reward_layers, config.reward_units)
        if config.contingency_scale > 0:  # seex.world_model.contingency
            self.contingency = Contingency(
                action_size, config.contingency_width, config.contingency_scale,
                config.contingency_mask_scale, config.contingency_threshold,
                config.contingency_change, config.contingency_score, config.contingency_gate,
                config.contingency_pairs, config.contingency_label,
                config.contingency_consistency_scale, config.contingency_head)
        if config.inverse_steps_scale > 0:  # seex.world_model.inverse_steps
            self.inverse_steps = InverseSteps(self.endo.encoder.outputs, action_size,
                                              config.inverse_steps, config.reward_layers,
                                              config.reward_units)

    def prewarm(self, sample: Callable[[], Batch]) -> dict[str, float]:
        """The contingency head's pre-warm (``world_model.contingency_prewarm`` steps of g
        alone, :meth:`Contingency.prewarm`), with the actions the model sees; ``{}`` when off."""
        steps = self.config.contingency_prewarm
        if not hasattr(self, "contingency") or steps == 0:
            return {}

        def pairs() -> tuple[Tensor, Tensor, Tensor]:
            data = sample()
            return data.image, self.seen_actions(data), data.is_first

        return self.contingency.prewarm(pairs, steps, self.config.contingency_prewarm_lr)

    def decode_parts(self, observed: dict[str, Observed]) -> dict[str, Tensor]:
        """Both decoders and the mixer on the posteriors: ``endo``, ``exo``, ``mask``,
        ``recon`` images ``[B, T, 3, S, S]``."""
        endo, endo_mask = self.endo.decode(observed["endo"].post.feat())
        exo, exo_mask = self.exo.decode(observed["exo"].post.feat())
        mask = self.mixer(endo_mask, exo_mask)
        return {"endo": endo, "exo": exo.float(), "mask": mask,
                "recon": mix_images(endo, exo, mask)}

    def image_losses(self, data: Batch, observed: dict[str, Observed],
                     update: int) -> tuple[dict[str, Tensor], dict[str, float],
                                           dict[str, Tensor]]:
        """``wm/recon`` (mixed image) and ``wm/exo_rec`` (exo decoder alone), with scales."""
        endo, endo_logits = self.endo.decode(observed["endo"].post.feat())
        exo, exo_logits = self.exo.decode(observed["exo"].post.feat())
        config = self.config
        metrics = {}
        mixed_exo_logits = exo_logits  # the exo mask logits each frame was mixed with
        if config.access_steps > 0:  # seex.world_model.access: the last k frames exo-blind
            recon, exo_rec, mask, mixed_exo_logits, metrics = access_image_losses(
                data.image, endo, exo, endo_logits, exo_logits, self.mixer, self.exo,
                observed["exo"].post, data.is_first, config.access_steps, mixed_image_losses,
                config.access_endo_grad)
        else:
            recon, exo_rec, mask = mixed_image_losses(data.image, endo, exo, endo_logits,
                                                      exo_logits, self.mixer)
        losses = {"wm/recon": recon, "wm/exo_rec": exo_rec}
        scales = {"wm/recon": config.image_scale,
                  "wm/exo_rec": self.alpha * self.progress(update)}
        metrics["wm/mask_mean"] = mask.mean()
        if config.endo_rec_scale > 0:
            losses["wm/endo_rec"] = self.nll(data.image, endo)
            scales["wm/endo_rec"] = config.endo_rec_scale
        if hasattr(self, "contingency"):
            logit = (self.mixer.logit(endo_logits, mixed_exo_logits)
                     if config.contingency_mask_scale > 0
                     or config.contingency_consistency_scale > 0 else None)
            for part, found in zip((losses, scales, metrics), self.contingency.losses(
                    data.image, self.seen_actions(data), data.is_first, logit), strict=True):
                part |= found
        if config.openloop_scale > 0:
            for part, found in zip((losses, scales, metrics), self.openloop(data, observed, update),
                                   strict=True):
                part |= found
        if config.mask_action_scale > 0:
            found, scale, gated = self.mask_action(data, observed["endo"], endo_logits,
                                                   exo_logits)
            metrics |= gated
            if found is not None:
                losses["wm/mask_action"], scales["wm/mask_action"] = found, scale
        return losses, scales, metrics

    def mask_action(self, data: Batch, endo: Observed, endo_logits: Tensor,
                    exo_logits: Tensor) -> tuple[Tensor | None, float, dict[str, Tensor]]:
        """``wm/mask_action`` (``None`` while its gate is shut: nothing is imagined then) with
        its gated scale, and its metrics (``action_nats``, the gate, the target's mean)
        (:mod:`seex.world_model.exclusive`)."""
        config, rssm = self.config, self.endo.rssm
        steps = config.mask_action_steps
        nats = action_nats(rssm, endo.post, endo.prior, data.action, data.is_first)
        on = gate(float(nats), config.mask_action_gate)
        metrics = {"wm/action_nats": nats, "wm/mask_action_gate": torch.tensor(on)}
        if on == 0:
            return None, 0.0, metrics
        target, valid = action_dependence(rssm, self.endo.decode, endo.post.detach(),
                                          data.action, data.is_first, steps,
                                          config.mask_action_temperature)
        logit = self.mixer.logit(endo_logits[:, steps:], exo_logits[:, steps:])
        metrics["wm/mask_action_target"] = target.mean()
        return (mask_action_loss(logit, target, valid), config.mask_action_scale * on,
                metrics)

    def openloop(self, data: Batch, observed: dict[str, Observed], update: int
                 ) -> tuple[dict[str, Tensor], dict[str, float], dict[str, Tensor]]:
        """``wm/openloop_recon`` and ``wm/openloop_mask`` with their scales (on the separation
        schedule) and the open-loop mask's mean (:mod:`seex.world_model.openloop`); the endo
        prior is given :meth:`seen_actions`. Nothing is imagined while the schedule is at 0."""
        config = self.config
        progress = self.progress(update)
        if progress == 0:
            return {}, {}, {}
        recon, area, mean = openloop_terms(
            self.endo, self.exo, self.mixer, observed["endo"].post, observed["exo"].post,
            data.image, self.seen_actions(data), data.is_first, config.openloop_steps)
        return ({"wm/openloop_recon": recon, "wm/openloop_mask": area},
                {"wm/openloop_recon": config.openloop_scale * progress,
                 "wm/openloop_mask": config.openloop_mask_scale * progress},
                {"wm/openloop_mask_mean": mean})

    def latent_losses(self, data: Batch, observed: dict[str, Observed]
                      ) -> tuple[dict[str, Tensor], dict[str, float], dict[str, Tensor]]:
        """The exogeneity adversary's two terms and the multi-step inverse term
        (:mod:`seex.world_model.inverse_steps`, on the endo embedding), those that are on."""
        losses, scales, metrics = {}, {}, {}
        action = self.seen_actions(data)
        if hasattr(self, "adversary"):
            head, confusion, r2 = self.adversary.losses(observed["exo"].post.feat(), action,
                                                        data.is_first)
            scale = self.config.exo_adversary_scale
            losses |= {"wm/exo_adversary": head, "wm/exo_confusion": confusion}
            scales |= {"wm/exo_adversary": scale, "wm/exo_confusion": scale}
            metrics["wm/exo_adversary_r2"] = r2
        if hasattr(self, "inverse_steps"):
            losses[INVERSE_STEPS], metrics[f"{INVERSE_STEPS}_r2"] = self.inverse_steps.losses(
                observed["endo"].embed, action, data.is_first)
            scales[INVERSE_STEPS] = self.config.inverse_steps_scale
        return losses, scales, metrics

    def progress(self, update: int) -> float:
        """How far the separation schedule is at an update (0 … 1)."""
        return separation_schedule(update, self.config.separation_delay,
                                   self.config.separation_ramp)

    def kl_scales(self, update: int) -> dict[str, float]:
        """Both KL weights, ramping from 1 to ``endo_kl_scale`` / ``exo_kl_scale`` (on the
        separation schedule, or on their own if ``kl_delay`` / ``kl_ramp`` are set)."""
        config = self.config
        delay = config.separation_delay if config.kl_delay is None else config.kl_delay
        ramp = config.separation_ramp if config.kl_ramp is None else config.kl_ramp
        progress = separation_schedule(update, delay, ramp)
        return {name: 1.0 + (scale - 1.0) * progress
                for name, scale in (("endo", self.config.endo_kl_scale),
                                    ("exo", self.config.exo_kl_scale))}

    def reconstruct(self, data: Batch) -> dict[str, Tensor]:
        """``recon``, ``endo``, ``exo`` images and the ``mask`` ``[B, T, 3, S, S]``."""
        return self.decode_parts(self.observe(data))
