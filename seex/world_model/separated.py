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

α may start at 0 and ramp up (``exo_rec_delay``, ``exo_rec_ramp``): Exo-Rec from the first
update lets the exogenous branch explain the whole image before the endogenous one has learned
anything, and the mask then has no reason to pick the endogenous branch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from seex.types import Observed, check_shape
from seex.world_model.base import WorldModel
from seex.world_model.branch import Branch

if TYPE_CHECKING:
    from seex.agent.config import WorldModelConfig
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

    def forward(self, endo: Tensor, exo: Tensor) -> Tensor:
        """Mask logits ``[..., 3, 64, 64]`` of both branches → final mask ``[..., 3, 64, 64]``."""
        check_shape("exo mask logits", exo, tuple(endo.shape))
        lead = endo.shape[:-3]
        x = torch.cat([endo, exo], -3).reshape(-1, 6, *endo.shape[-2:])
        y = self.conv(x)
        if self.squash == "sigmoid":
            mask = torch.sigmoid(y.float())
        else:
            mask = y.float().reshape(-1, 2, 3, *endo.shape[-2:]).softmax(1)[:, 0]
        return mask.reshape(*lead, 3, *endo.shape[-2:])


def exo_rec_schedule(alpha: float, update: int, delay: int, ramp: int) -> float:
    """α at a given update: 0 for ``delay`` updates, then a linear ramp over ``ramp`` updates."""
    if update < delay:
        return 0.0
    if ramp <= 0:
        return alpha
    return alpha * min(1.0, (update - delay + 1) / ramp)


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

    def decode_parts(self, observed: dict[str, Observed]) -> dict[str, Tensor]:
        """Both decoders and the mixer on the posteriors: ``endo``, ``exo``, ``mask``,
        ``recon`` images ``[B, T, 3, 64, 64]``."""
        endo, endo_mask = self.endo.decode(observed["endo"].post.feat())
        exo, exo_mask = self.exo.decode(observed["exo"].post.feat())
        mask = self.mixer(endo_mask, exo_mask)
        recon = mask * endo.float() + (1.0 - mask) * exo.float()
        return {"endo": endo, "exo": exo, "mask": mask, "recon": recon}

    def image_losses(self, data: Batch, observed: dict[str, Observed],
                     update: int) -> tuple[dict[str, Tensor], dict[str, float],
                                           dict[str, Tensor]]:
        """``wm/recon`` (mixed image) and ``wm/exo_rec`` (exo decoder alone), with scales."""
        parts = self.decode_parts(observed)
        losses = {"wm/recon": self.nll(data.image, parts["recon"]),
                  "wm/exo_rec": self.nll(data.image, parts["exo"])}
        config = self.config
        scales = {"wm/recon": config.image_scale,
                  "wm/exo_rec": exo_rec_schedule(self.alpha, update, config.exo_rec_delay,
                                                 config.exo_rec_ramp)}
        metrics = {"wm/mask_mean": parts["mask"].mean().detach()}
        return losses, scales, metrics

    def reconstruct(self, data: Batch) -> dict[str, Tensor]:
        """``recon``, ``endo``, ``exo`` images and the ``mask`` ``[B, T, 3, 64, 64]``."""
        return self.decode_parts(self.observe(data))
