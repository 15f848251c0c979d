"""Convolutional image encoder and transposed-convolution decoder (DreamerV2 / URLB-pixels).

Both work on 64×64 images over any leading batch dims ``[..., 3, 64, 64]``.

Encoder: 4 convs, kernel 4, stride 2, no padding, channels ``depth × (1, 2, 4, 8)``, ELU; the
spatial size goes 64 → 31 → 14 → 6 → 2, so the embedding has ``32 × depth`` entries (1536 at
``depth = 48``).

Decoder: Linear(feat → 32 × depth), reshape to ``(32 × depth, 1, 1)``, 4 transposed convs with
kernels 5, 5, 6, 6, stride 2 (1 → 5 → 13 → 30 → 64), ELU between them and no activation after
the last (URLB-pixels' ELU after the last layer is a quirk not copied). ``outputs`` is 3 for an
image, 6 for an image plus 3 mask logits (SeeX branch decoders, paper Appendix D.1).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

IMAGE_SHAPE = (3, 64, 64)
_KERNELS = (5, 5, 6, 6)


def _check_image(x: Tensor) -> None:
    if tuple(x.shape[-3:]) != IMAGE_SHAPE:
        raise ValueError(f"image: expected [..., 3, 64, 64], got {tuple(x.shape)}")


class ConvEncoder(nn.Module):
    """Image ``[..., 3, 64, 64]`` → embedding ``[..., 32 * depth]``.

    Args:
        depth: channels of the first conv (48 in the paper).
        channels_last: run the convs in ``channels_last`` memory format.
    """

    def __init__(self, depth: int, channels_last: bool = False):
        super().__init__()
        widths = (3, depth, 2 * depth, 4 * depth, 8 * depth)
        blocks: list[nn.Module] = []
        for cin, cout in zip(widths[:-1], widths[1:], strict=True):
            blocks += [nn.Conv2d(cin, cout, 4, stride=2), nn.ELU()]
        self.net = nn.Sequential(*blocks)
        self.outputs = 32 * depth
        self.channels_last = channels_last

    def forward(self, image: Tensor) -> Tensor:
        """Encode ``[..., 3, 64, 64]`` into ``[..., 32 * depth]``."""
        _check_image(image)
        lead = image.shape[:-3]
        x = image.reshape(-1, *IMAGE_SHAPE)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        return self.net(x).reshape(*lead, self.outputs)


class ConvDecoder(nn.Module):
    """Feature ``[..., F]`` → image (and mask logits) ``[..., outputs, 64, 64]``.

    Args:
        inputs: feature size ``F``.
        depth: channels of the last hidden transposed conv (48 in the paper).
        outputs: output channels (3: image; 6: image and mask logits).
        channels_last: run the convs in ``channels_last`` memory format.
    """

    def __init__(self, inputs: int, depth: int, outputs: int = 3, channels_last: bool = False):
        super().__init__()
        self.width = 32 * depth
        self.linear = nn.Linear(inputs, self.width)
        widths = (self.width, 4 * depth, 2 * depth, depth, outputs)
        blocks: list[nn.Module] = []
        for i, kernel in enumerate(_KERNELS):
            blocks.append(nn.ConvTranspose2d(widths[i], widths[i + 1], kernel, stride=2))
            if i < len(_KERNELS) - 1:
                blocks.append(nn.ELU())
        self.net = nn.Sequential(*blocks)
        self.inputs, self.outputs = inputs, outputs
        self.channels_last = channels_last

    def forward(self, feat: Tensor) -> Tensor:
        """Decode ``[..., F]`` into ``[..., outputs, 64, 64]``."""
        if feat.shape[-1] != self.inputs:
            raise ValueError(f"decoder input: expected [..., {self.inputs}], "
                             f"got {tuple(feat.shape)}")
        lead = feat.shape[:-1]
        x = self.first_layer(self.linear(feat).reshape(-1, self.width))
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        separate_bias = _reduced_precision_cpu(x)
        for module in self.net[1:]:
            if separate_bias and isinstance(module, nn.ConvTranspose2d):
                x = nn.functional.conv_transpose2d(x, module.weight, None, module.stride)
                x = channel_bias(x, module.bias)
            else:
                x = module(x)
        return x.reshape(*lead, self.outputs, 64, 64)

    def first_layer(self, x: Tensor) -> Tensor:
        """The first transposed conv on its ``1 × 1`` input, ``[N, 32·depth]`` → ``[N, 4·depth,
        5, 5]``, computed as the matrix product it equals (PyTorch's CPU transposed conv is
        ~10× slower on a 1 × 1 input; the parameters stay those of the ConvTranspose2d)."""
        layer = self.net[0]
        weight = layer.weight.flatten(1)  # [in, out · 5 · 5]
        out = nn.functional.linear(x, weight.T).unflatten(-1, layer.weight.shape[1:])
        return out + layer.bias[:, None, None].to(out.dtype)


def _reduced_precision_cpu(x: Tensor) -> bool:
    """Whether convs on ``x`` run in bf16/fp16 on a CPU (the input's dtype or autocast)."""
    return x.device.type == "cpu" and (x.dtype in (torch.bfloat16, torch.float16)
                                       or torch.is_autocast_enabled("cpu"))


def channel_bias(x: Tensor, bias: Tensor) -> Tensor:
    """``x [N, C, H, W] + bias [C]`` in ``x``'s dtype, the bias gradient summed over contiguous
    rows ``[N, C, H·W]`` first.

    The decoder's transposed convs add their bias this way when they run in bf16 on a CPU:
    there oneDNN's backward spends about as long on the bias gradient as on the input and
    weight gradients together (the ``small`` decoder forward + backward: 1.26× faster this way
    with 6 output channels, 1.16× with 3, ``bench/decoder.py``). In fp32 this way was measured
    slower, and the bias stays inside the conv."""
    return _ChannelBias.apply(x, bias)


class _ChannelBias(torch.autograd.Function):
    """Forward and backward of :func:`channel_bias`."""

    @staticmethod
    def forward(ctx, x: Tensor, bias: Tensor) -> Tensor:
        ctx.bias_dtype = bias.dtype
        return x + bias.to(x.dtype)[:, None, None]

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, Tensor]:
        rows = grad.reshape(*grad.shape[:2], -1)  # [N, C, H·W]
        # sums of contiguous rows in grad's dtype (bf16: 8× faster than asking for an fp32
        # result, with the relative error of oneDNN's own bf16 bias gradient, ~2e-3)
        return grad, rows.sum(-1).to(ctx.bias_dtype).sum(0)
