"""Random-shift augmentation of image sequences (DrQ style, paper §5.6).

See :class:`seex.run.config.AugmentConfig` for how the paper's setting is read.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def random_shift(images: torch.Tensor, pad: int, generator: torch.Generator | None = None,
                 copies: int = 1) -> torch.Tensor:
    """Shift every sequence by one random offset in ``[-pad, pad]`` pixels per axis.

    Args:
        images: uint8 ``[B, T, H, W, C]``.
        pad: maximum shift; borders are filled by replicating the edge pixels.
        generator: torch generator of the offsets.
        copies: independently shifted copies of each sequence (output batch ``B * copies``,
            copies of a sequence adjacent).

    Returns:
        uint8 ``[B * copies, T, H, W, C]``; every frame of a sequence shares its offset.
    """
    if images.ndim != 5:
        raise ValueError(f"images must be [B, T, H, W, C], got shape {tuple(images.shape)}")
    images = images.repeat_interleave(copies, dim=0) if copies > 1 else images
    batch, time, height, width, channels = images.shape
    frames = images.permute(0, 1, 4, 2, 3).reshape(batch, time * channels, height, width)
    padded = F.pad(frames.float(), (pad, pad, pad, pad), mode="replicate")
    offset = torch.randint(0, 2 * pad + 1, (batch, 2), generator=generator)
    rows = (offset[:, :1] + torch.arange(height)).to(images.device)  # [B, H]
    cols = (offset[:, 1:] + torch.arange(width)).to(images.device)  # [B, W]
    index = torch.arange(batch, device=images.device)[:, None, None]
    shifted = padded.permute(0, 2, 3, 1)[index, rows[:, :, None], cols[:, None, :]]  # [B,H,W,TC]
    out = shifted.reshape(batch, height, width, time, channels).permute(0, 3, 1, 2, 4)
    return out.to(torch.uint8).contiguous()


def augment_batch(batch: dict[str, torch.Tensor], pad: int, copies: int,
                  generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
    """A replay batch with shifted images (other keys repeated to match ``copies``)."""
    out = {key: value.repeat_interleave(copies, dim=0) if copies > 1 else value
           for key, value in batch.items() if key != "image"}
    out["image"] = random_shift(batch["image"], pad, generator, copies)
    return out
