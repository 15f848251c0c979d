"""Convolutional image encoder and transposed-convolution decoder (DreamerV2 / URLB-pixels).

Both work on square images of side ``S`` over any leading batch dims ``[..., 3, S, S]``; ``S``
is 64 (URLB-pixels', the default) or another multiple of 8 from 48 on
(:func:`seex.nets.image.check_image_size`). At 64 the nets are URLB-pixels' exactly.

Encoder: 4 convs, kernel 4, stride 2, no padding, channels ``depth × (1, 2, 4, 8)``, ELU; the
spatial size goes 64 → 31 → 14 → 6 → 2, so the embedding has ``32 × depth`` entries (1536 at
``depth = 48``). At another size the same convs end at a larger map (80 → 39 → 18 → 8 → 3,
128 → 63 → 30 → 14 → 6), flattened as at 64: ``8 × depth × side²`` entries.

Decoder: Linear(feat → 32 × depth), reshape to ``(32 × depth, 1, 1)``, 4 transposed convs with
kernels 5, 5, 6, 6, stride 2 (1 → 5 → 13 → 30 → 64), ELU between them and no activation after
the last (URLB-pixels' ELU after the last layer is a quirk not copied). ``outputs`` is 3 for an
image, 6 for an image plus 3 mask logits (SeeX branch decoders, paper Appendix D.1). At another
size only the first kernel changes, ``k = (S − 24) / 8`` (1 → k → 2k + 3 → 4k + 10 → 8k + 24:
7 at 80, 13 at 128). That keeps the ``1 × 1`` start, so the Linear, the last three layers and
the first layer's matrix-product form (:meth:`ConvDecoder.first_layer`) stay as they are, and
sizes come every 8 pixels. The other natural choice, a Linear to a ``(32 × depth, s, s)`` start
and kernels 5, 5, 6, 6 (sizes ``16 s + 48``: every 16 pixels), grows two layers with the image
instead of one: the Linear's output and the first transposed conv's input both by ``s²``
(counted at 128, ``s = 5``, depth 48 and 1224 features: 4.6e8 FLOPs a frame for the Linear and
the first transposed conv, against 1.0e8 for this choice's).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from seex.nets.image import DEFAULT_SIZE, check_image_size, encoder_side

_KERNELS = (5, 6, 6)  # of the last three transposed convs; the first's follows the image size


class ConvEncoder(nn.Module):
    """Image ``[..., 3, S, S]`` → embedding ``[..., 8 * depth * side²]`` (``32 * depth`` at
    ``S = 64``).

    Args:
        depth: channels of the first conv (48 in the paper).
        channels_last: run the convs in ``channels_last`` memory format.
        image_size: ``S`` (:func:`seex.nets.image.check_image_size`).
    """

    def __init__(self, depth: int, channels_last: bool = False,
                 image_size: int = DEFAULT_SIZE):
        super().__init__()
        check_image_size(image_size)
        widths = (3, depth, 2 * depth, 4 * depth, 8 * depth)
        blocks: list[nn.Module] = []
        for cin, cout in zip(widths[:-1], widths[1:], strict=True):
            blocks += [nn.Conv2d(cin, cout, 4, stride=2), nn.ELU()]
        self.net = nn.Sequential(*blocks)
        self.image_shape = (3, image_size, image_size)
        self.outputs = 8 * depth * encoder_side(image_size) ** 2
        self.channels_last = channels_last

    def forward(self, image: Tensor) -> Tensor:
        """Encode ``[..., 3, S, S]`` into ``[..., outputs]``."""
        if tuple(image.shape[-3:]) != self.image_shape:
            raise ValueError(f"image: expected [..., {', '.join(map(str, self.image_shape))}], "
                             f"got {tuple(image.shape)}")
        lead = image.shape[:-3]
        x = image.reshape(-1, *self.image_shape)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        return self.net(x).reshape(*lead, self.outputs)


class ConvDecoder(nn.Module):
    """Feature ``[..., F]`` → image (and mask logits) ``[..., outputs, S, S]``.

    Args:
        inputs: feature size ``F``.
        depth: channels of the last hidden transposed conv (48 in the paper).
        outputs: output channels (3: image; 6: image and mask logits).
        channels_last: run the convs in ``channels_last`` memory format.
        image_size: ``S`` (:func:`seex.nets.image.check_image_size`).
    """

    def __init__(self, inputs: int, depth: int, outputs: int = 3, channels_last: bool = False,
                 image_size: int = DEFAULT_SIZE):
        super().__init__()
        self.width = 32 * depth
        self.linear = nn.Linear(inputs, self.width)
        widths = (self.width, 4 * depth, 2 * depth, depth, outputs)
        kernels = (check_image_size(image_size), *_KERNELS)
        blocks: list[nn.Module] = []
        for i, kernel in enumerate(kernels):
            blocks.append(nn.ConvTranspose2d(widths[i], widths[i + 1], kernel, stride=2))
            if i < len(kernels) - 1:
                blocks.append(nn.ELU())
        self.net = nn.Sequential(*blocks)
        self.image_size = image_size
        self.inputs, self.outputs = inputs, outputs
        self.channels_last = channels_last

    def forward(self, feat: Tensor) -> Tensor:
        """Decode ``[..., F]`` into ``[..., outputs, S, S]``."""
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
        return x.reshape(*lead, self.outputs, self.image_size, self.image_size)

    def first_layer(self, x: Tensor) -> Tensor:
        """The first transposed conv on its ``1 × 1`` input, ``[N, 32·depth]`` → ``[N, 4·depth,
        k, k]`` (``k = 5`` at 64), computed as the matrix product it equals (PyTorch's CPU
        transposed conv is ~10× slower on a 1 × 1 input; the parameters stay those of the
        ConvTranspose2d)."""
        layer = self.net[0]
        weight = layer.weight.flatten(1)  # [in, out · k · k]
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
