"""Fused kernels of SeeX's mask mix (:mod:`seex.world_model.separated` holds the model).

* :func:`mix_logits`: the mixer's 1×1 conv over ``[m⁺, m⁻]`` as two channel contractions;
* :func:`sigmoid_mix_losses`: the sigmoid mask ``m``, the mixed image
  ``ô = m ⊙ ô⁺ + (1 - m) ⊙ ô⁻`` and both image losses (the mixed reconstruction and Exo-Rec) in
  one pass over blocks of frames, with their gradients (:class:`SigmoidMixLosses`).

Both give the numbers of the plain ops (``tests/test_world_model.py``), faster on a CPU
(``bench/mix.py``).
"""

from __future__ import annotations

import torch
from torch import Tensor


def at_least_fp32(x: Tensor) -> Tensor:
    """``x`` in at least fp32 (bf16/fp16 decoder outputs are mixed in fp32)."""
    return x if x.dtype == torch.float64 else x.float()


def mix_logits(endo: Tensor, exo: Tensor, weight: Tensor, bias: Tensor,
                out: Tensor | None = None) -> Tensor:
    """The 1×1 conv ``[..., 3+3, H, W] → [..., O, H, W]`` as two channel contractions over
    ``[M, 3, H·W]`` frames (one ``baddbmm`` with the bias, one in place, each of a weight half
    expanded without a copy): the same numbers as ``conv2d``, several times faster on a CPU
    (``bench/mix.py``), no concatenation; in at least fp32 also under autocast. ``out``: an
    ``[M, O, H·W]`` buffer to write into."""
    weight, bias = at_least_fp32(weight), at_least_fp32(bias)
    endo_frames, exo_frames = frame_views(at_least_fp32(endo), at_least_fp32(exo))
    frames, outputs = len(endo_frames), weight.shape[0]
    with torch.autocast(endo.device.type, enabled=False):  # in at least fp32, as the fused mix
        logits = torch.baddbmm(bias[:, None].expand(frames, outputs, 1),
                               weight[:, :3].expand(frames, outputs, 3), endo_frames, out=out)
        logits.baddbmm_(weight[:, 3:].expand(frames, outputs, 3), exo_frames)
    return logits.reshape(*endo.shape[:-3], outputs, *endo.shape[-2:])


def channel_matmul(weight: Tensor, x: Tensor, out: Tensor | None = None) -> Tensor:
    """``weight [O, C]`` applied over the channel dim of ``x [..., C, H, W]``: one ``bmm`` of
    the weight, expanded without a copy, with ``[M, C, H·W]`` (into ``out`` if given).
    ``torch.matmul`` with the 2-D weight folds ``x`` into ``[M·H·W, C]`` (a transposed copy
    and a slow ``[N, 3] @ [3, 3]`` GEMM), several times slower on a CPU, like ``einsum`` and
    ``conv2d`` (``bench/mix.py``)."""
    flat = frame_views(x)[0]
    result = torch.bmm(weight.expand(len(flat), *weight.shape), flat, out=out)
    return result.reshape(*x.shape[:-3], weight.shape[0], *x.shape[-2:])


def mix_images(endo: Tensor, exo: Tensor, mask: Tensor) -> Tensor:
    """``ô = m ⊙ ô⁺ + (1 - m) ⊙ ô⁻`` in at least fp32."""
    exo = at_least_fp32(exo)
    return exo + mask * (at_least_fp32(endo) - exo)


MIX_CHUNK = 8
"""Frames per block of the fused mask mix: each block's temporaries (8 × 3 × 64 × 64 fp32,
384 KiB each) stay in a core's cache instead of streaming full-batch tensors through memory
(8 was measured faster than 32, 64 and the whole batch at the ``small`` preset)."""


def sigmoid_mix_losses(target: Tensor, endo: Tensor, exo: Tensor, endo_logits: Tensor,
                       exo_logits: Tensor, weight: Tensor, bias: Tensor,
                       chunk: int = MIX_CHUNK) -> tuple[Tensor, Tensor, Tensor]:
    """``(recon, exo_rec, mask)`` of the sigmoid mix with the mixer's ``weight [3, 6]`` and
    ``bias [3]`` (:class:`SigmoidMixLosses`), outside autocast in its own dtypes (≥ fp32)."""
    with torch.autocast(target.device.type, enabled=False):
        return SigmoidMixLosses.apply(at_least_fp32(target), endo, exo, endo_logits,
                                      exo_logits, weight, bias, chunk)


def frame_views(*images: Tensor) -> list[Tensor]:
    """Images ``[..., 3, H, W]`` as ``[M, 3, H·W]`` views (M frames)."""
    return [x.reshape(-1, x.shape[-3], x.shape[-2] * x.shape[-1]) for x in images]


class SigmoidMixLosses(torch.autograd.Function):
    """Fused sigmoid mask mix and both image losses
    (:func:`seex.world_model.separated.mixed_image_losses`), in blocks of ``chunk`` frames
    computed in at least fp32.

    With ``r = m ⊙ ô⁺ + (1 - m) ⊙ ô⁻ - o``, ``d = ô⁻ - o``, ``m = σ(W⁺ l⁺ + W⁻ l⁻ + b)`` per
    pixel, ``recon = Σ r² / 2N`` and ``exo_rec = Σ d² / 2N``, the forward pass stores (times N)
    ``∂recon/∂ô⁺ = m r``, ``∂recon/∂ô⁻ = (1 - m) r``, ``∂exo_rec/∂ô⁻ = d``,
    ``∂recon/∂l^± = W^±ᵀ g`` with ``g = r ⊙ (ô⁺ - ô⁻) ⊙ m ⊙ (1 - m)``, and the mixer's
    ``Σ g l^±ᵀ`` and ``Σ g``; backward multiplies them by the upstream gradients. The four
    image-sized ones are stored in the inputs' dtypes (bf16 under autocast: half the memory
    traffic of fp32, within two bf16 roundings of the exact gradient); the block temporaries
    are allocated once and reused. At the ``small`` preset (256 frames of bf16 decoder outputs,
    one thread) forward + backward takes 43 ms, the same losses in autograd ops 108 ms
    (``bench/mix.py``).
    """

    @staticmethod
    def forward(ctx, target, endo, exo, endo_logits, exo_logits, weight, bias, chunk):
        o_all, e_all, x_all, el_all, xl_all = frame_views(target, endo, exo, endo_logits,
                                                      exo_logits)
        wide = o_all.dtype  # fp32, or fp64
        weight, bias = weight.to(wide), bias.to(wide)
        plus_t, minus_t = weight[:, :3].T, weight[:, 3:].T  # W⁺ᵀ, W⁻ᵀ: for ∂/∂l⁺, ∂/∂l⁻
        mask = torch.empty(o_all.shape, dtype=wide, device=o_all.device)
        # per unit of upstream gradient, times N, in the inputs' dtypes: recon w.r.t. ô⁺, ô⁻,
        # l⁺, l⁻, and exo_rec w.r.t. ô⁻
        parts = [torch.empty(o_all.shape, dtype=x.dtype, device=o_all.device)
                 for x in (e_all, x_all, el_all, xl_all, x_all)]
        d_endo, d_exo, d_endo_logits, d_exo_logits, d_exo_rec = parts
        d_weight = torch.zeros_like(weight)
        d_bias = torch.zeros_like(bias)
        recon = o_all.new_zeros(())
        exo_rec = o_all.new_zeros(())
        # block buffers, reused (fresh full-size temporaries cost page faults on every block)
        size = (min(chunk, len(mask)), *o_all.shape[1:])
        el, xl, x, gap, error, part = (torch.empty(size, dtype=wide, device=o_all.device)
                                       for _ in range(6))
        for start in range(0, len(mask), chunk):
            block = slice(start, start + chunk)
            o, m = o_all[block], mask[block]
            n = len(o)
            el_, xl_, x_, gap_, error_, part_ = (v[:n] for v in (el, xl, x, gap, error, part))
            el_.copy_(el_all[block])
            xl_.copy_(xl_all[block])
            mix_logits(el_[..., None], xl_[..., None], weight, bias, out=m).sigmoid_()
            x_.copy_(x_all[block])
            gap_.copy_(e_all[block]).sub_(x_)  # ô⁺ - ô⁻
            exo_error = x_.sub_(o)  # d = ô⁻ - o
            torch.addcmul(exo_error, m, gap_, out=error_)  # r
            recon += torch.dot(error_.view(-1), error_.view(-1))
            exo_rec += torch.dot(exo_error.view(-1), exo_error.view(-1))
            d_exo_rec[block] = exo_error
            torch.mul(m, error_, out=part_)  # m r
            d_endo[block] = part_
            d_exo[block] = error_.sub_(part_)  # (1 - m) r
            grad = gap_.mul_(m).mul_(error_)  # g = (ô⁺ - ô⁻) m (1 - m) r
            d_endo_logits[block] = channel_matmul(plus_t, grad[..., None], out=part_)[..., 0]
            d_exo_logits[block] = channel_matmul(minus_t, grad[..., None], out=part_)[..., 0]
            d_weight[:, :3] += torch.bmm(grad, el_.transpose(1, 2)).sum(0)
            d_weight[:, 3:] += torch.bmm(grad, xl_.transpose(1, 2)).sum(0)
            d_bias += grad.sum((0, 2))
        frames = target[..., 0, 0, 0].numel()
        ctx.save_for_backward(*parts, d_weight, d_bias)
        ctx.frames = frames
        ctx.shapes = [x.shape for x in (endo, exo, endo_logits, exo_logits)]
        ctx.mark_non_differentiable(mask)
        ctx.set_materialize_grads(False)  # no zero-filled gradient for the unused mask
        return 0.5 * recon / frames, 0.5 * exo_rec / frames, mask.reshape(target.shape)

    @staticmethod
    def backward(ctx, grad_recon, grad_exo_rec, grad_mask):
        d_endo, d_exo, d_endo_logits, d_exo_logits, d_exo_rec, d_weight, d_bias = (
            ctx.saved_tensors)
        zero = d_weight.new_zeros(())
        recon = zero if grad_recon is None else grad_recon / ctx.frames
        exo_rec = zero if grad_exo_rec is None else grad_exo_rec / ctx.frames
        grads = (d_endo * recon, torch.addcmul(d_exo * recon, d_exo_rec, exo_rec),
                 d_endo_logits * recon, d_exo_logits * recon)
        return (None, *(g.view(shape) for g, shape in zip(grads, ctx.shapes, strict=True)),
                d_weight * recon, d_bias * recon, None)
