"""From a replay batch (``docs/interfaces.md``) to the tensors the world model reads."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from seex.types import check_shape


@dataclass
class Batch:
    """A replay batch on the agent's device.

    Attributes:
        image: ``[B, T, 3, S, S]`` float in [-0.5, 0.5] (``x / 255 - 0.5``, channels first).
        action: ``[B, T, A]``; ``action[:, t] = a_{t-1}`` (zeros where ``is_first``).
        reward: ``[B, T]``; ``reward[:, t] = r_t`` received with ``o_t``.
        is_first: ``[B, T]`` bool.
    """

    image: Tensor
    action: Tensor
    reward: Tensor
    is_first: Tensor

    @property
    def shape(self) -> tuple[int, int]:
        """``(B, T)``."""
        return tuple(self.is_first.shape)


def to_image(uint8: Tensor) -> Tensor:
    """``uint8 [..., S, S, 3]`` → float ``[..., 3, S, S]`` in [-0.5, 0.5]."""
    return uint8.movedim(-1, -3).float() / 255.0 - 0.5


def from_image(image: Tensor) -> Tensor:
    """Float ``[..., 3, S, S]`` in [-0.5, 0.5] → ``uint8 [..., S, S, 3]`` (clipped)."""
    return ((image.float() + 0.5).clamp(0, 1) * 255.0).round().to(torch.uint8).movedim(-3, -1)


def prepare_batch(batch: dict[str, Tensor], action_size: int, device: torch.device,
                  image_size: int = 64) -> Batch:
    """Check a replay batch's shapes, move it to ``device`` and convert its images.

    Args:
        batch: ``image uint8 [B, T, S, S, 3]``, ``action [B, T, A]``, ``reward [B, T]``,
            ``is_first bool [B, T]`` (other keys are ignored).
        action_size: ``A``.
        device: target device.
        image_size: ``S`` (``world_model.image_size``).
    """
    image = batch["image"]
    size, length = image.shape[:2]
    check_shape("batch['image']", image, (size, length, image_size, image_size, 3))
    check_shape("batch['action']", batch["action"], (size, length, action_size))
    check_shape("batch['is_first']", batch["is_first"], (size, length))
    reward = batch.get("reward", torch.zeros(size, length))
    check_shape("batch['reward']", reward, (size, length))
    move = {"device": device, "non_blocking": True}
    return Batch(image=to_image(image.to(**move)), action=batch["action"].to(**move).float(),
                 reward=reward.to(**move).float(), is_first=batch["is_first"].to(**move).bool())
