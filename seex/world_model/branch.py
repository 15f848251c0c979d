"""One branch of a world model: encoder + RSSM + decoder. SeeX builds it twice.

The endogenous branch's RSSM takes the action (``q(s⁺_t | s⁺_{t-1}, a_{t-1})``); the exogenous
branch is the same class with ``action_size = 0`` (``q(s⁻_t | s⁻_{t-1})``, no action input).
With ``mask = True`` the decoder has 6 output channels: a 3-channel image and 3 mask logits.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from torch import Tensor, nn

from seex.nets import ConvDecoder, ConvEncoder
from seex.rssm import RSSM, kl_loss
from seex.types import Observed

if TYPE_CHECKING:
    from seex.world_model.config import WorldModelConfig
    from seex.world_model.data import Batch


class Branch(nn.Module):
    """Encoder ``E``, RSSM and decoder ``D`` of one latent process.

    Args:
        config: sizes (``WorldModelConfig``).
        action_size: action size; 0 for the action-free exogenous branch.
        mask: decode 3 mask logits next to the image.
        channels_last: convolutions in channels_last memory format.
    """

    def __init__(self, config: WorldModelConfig, action_size: int, mask: bool,
                 channels_last: bool = False):
        super().__init__()
        self.encoder = ConvEncoder(config.encoder_depth, channels_last, config.image_size)
        self.rssm = RSSM(self.encoder.outputs, action_size, config.deter, config.hidden,
                         config.stoch, config.classes, config.unimix,
                         zero_actions=config.zero_actions and action_size > 0)
        self.decoder = ConvDecoder(self.rssm.feat_size, config.decoder_depth,
                                   6 if mask else 3, channels_last, config.image_size)
        self.mask = mask
        self.kl_balance = config.kl_balance
        own_free = config.endo_kl_free if action_size else config.exo_kl_free
        self.kl_free = config.kl_free if own_free is None else own_free

    @property
    def feat_size(self) -> int:
        """``F`` of this branch's latent state."""
        return self.rssm.feat_size

    def observe(self, data: Batch) -> Observed:
        """Embed ``data.image`` ``[B, T, 3, S, S]`` and filter it into posteriors/priors."""
        embed = self.encoder(data.image)
        action = data.action if self.rssm.action_size else None
        post, prior = self.rssm.observe(embed, action, data.is_first)
        return Observed(embed=embed, post=post, prior=prior)

    def decode(self, feat: Tensor) -> tuple[Tensor, Tensor | None]:
        """Feature ``[..., F]`` → image mean ``[..., 3, S, S]`` and mask logits (or None)."""
        out = self.decoder(feat)
        if not self.mask:
            return out, None
        image, mask = out.split(3, dim=-3)  # backward: one cat (slices: two zero-filled copies)
        return image, mask

    def kl(self, observed: Observed) -> tuple[Tensor, Tensor]:
        """Balanced KL loss with free nats and the mean KL of this branch (scalars)."""
        return kl_loss(observed.post.logits, observed.prior.logits, self.kl_balance,
                       self.kl_free)
