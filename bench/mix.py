"""SeeX's mask mixing: the 1×1 channel contraction four ways (a benchmark, not a test).

The mask-mixing model applies a ``[3, 6]`` weight over the channels of both branches' mask
logits ``[M, 3, 64, 64]`` (``M = B·T`` frames). The FLOPs are trivial; what costs is how the
contraction is laid out. Times forward + backward (the world model's update does both) of:

* ``bmm``: what seex uses (``seex.nets.mix.mix_logits``): one batched matmul
  per branch (``baddbmm``, the bias in the first) of the weight half, expanded without a copy,
  with ``[M, 3, H·W]``;
* ``matmul``: ``torch.matmul(weight, x)`` with the 2-D weight, which folds ``x`` into
  ``[M·H·W, 3]`` (a transposed copy and an ``[N, 3] @ [3, 3]`` GEMM);
* ``einsum``: ``einsum("oc,mchw->mohw")``;
* ``conv2d``: a 1×1 convolution of the concatenated 6 channels (what the paper describes).

All four give the same numbers (checked here); the ratios are each one's time over ``bmm``'s,
measured in this one process.

Then the whole mix with both image losses, forward + backward into the four decoder outputs,
as the world model computes it (``seex.world_model.separated.mixed_image_losses``: one fused
function in blocks of ``MIX_CHUNK`` frames) against the same losses as plain autograd ops
(``autograd_image_losses``: the mixer module, ``m ⊙ ô⁺ + (1 - m) ⊙ ô⁻``, two Gaussian NLLs),
with bf16 decoder outputs (as under autocast) and fp32 ones; the ratio is autograd's time over
the fused one's.

    python bench/mix.py --frames 256 --threads 1
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

import torch
import torch.nn.functional as F
from timing import interleaved_ms, machine

from seex.nets.mix import mix_logits
from seex.world_model.separated import MaskMixer, autograd_image_losses, mixed_image_losses


def variants() -> dict:
    """name → function ``(endo, exo, weight [3, 6], bias [3]) → logits [M, 3, 64, 64]``."""

    def by(contract):
        return lambda endo, exo, w, b: (contract(w[:, :3], endo) + contract(w[:, 3:], exo)
                                        + b[:, None, None])

    def matmul(w, x):
        flat = x.reshape(x.shape[0], 3, -1)
        return torch.matmul(w, flat).reshape(x.shape[0], w.shape[0], *x.shape[-2:])

    return {"bmm": mix_logits, "matmul": by(matmul),
            "einsum": by(lambda w, x: torch.einsum("oc,mchw->mohw", w, x)),
            "conv2d": lambda endo, exo, w, b: F.conv2d(torch.cat([endo, exo], 1),
                                                       w[:, :, None, None], b)}


def time_losses(frames: int, repeats: int) -> dict[str, float]:
    """ms of forward + backward of both losses, fused and autograd, bf16 and fp32 inputs."""
    torch.manual_seed(0)
    mixer = MaskMixer("sigmoid")
    target = torch.rand(frames, 3, 64, 64) - 0.5
    ms = {}
    for dtype in (torch.bfloat16, torch.float32):
        inputs = [torch.randn(frames, 3, 64, 64).to(dtype).requires_grad_() for _ in range(4)]
        paths = {"fused": functools.partial(mixed_image_losses, target, *inputs, mixer),
                 "autograd": functools.partial(autograd_image_losses, target, *inputs, mixer)}
        values = {name: [float(v.detach()) for v in path()[:2]] for name, path in paths.items()}
        assert all(abs(a - b) <= 1e-4 * abs(b) for a, b in zip(*values.values(), strict=True))
        def both(path, inputs=inputs):
            def one_pass() -> None:
                recon, exo_rec = path()[:2]
                torch.autograd.grad(recon + exo_rec, inputs)

            return one_pass

        precision = "bf16" if dtype == torch.bfloat16 else "fp32"
        times = interleaved_ms({name: both(path) for name, path in paths.items()}, repeats)
        ms |= {f"{name}_{precision}": value for name, value in times.items()}
    return ms


def main() -> None:
    """Time every variant, check they agree, print and write the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=256, help="M = B·T (small preset: 256)")
    parser.add_argument("--repeats", type=int, default=10, help="timed forward+backward passes")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--out", default="bench/results/mix.json", help="JSON file")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    endo = torch.randn(args.frames, 3, 64, 64, requires_grad=True)
    exo = torch.randn(args.frames, 3, 64, 64, requires_grad=True)
    weight = torch.randn(3, 6, requires_grad=True)
    bias = torch.randn(3, requires_grad=True)
    grad = torch.randn(args.frames, 3, 64, 64)
    reference = variants()["bmm"](endo, exo, weight, bias).detach()
    for function in variants().values():  # the same numbers
        torch.testing.assert_close(function(endo, exo, weight, bias).detach(), reference,
                                   rtol=1e-4, atol=1e-4)
    ms = interleaved_ms({name: functools.partial(
        lambda f: f(endo, exo, weight, bias).backward(grad), function)
        for name, function in variants().items()}, args.repeats)
    result = {"machine": machine(),
              "frames": args.frames, "threads": args.threads, "torch": torch.__version__,
              "ms_forward_backward": ms,
              "over_bmm": {name: value / ms["bmm"] for name, value in ms.items()}}
    for name, value in ms.items():
        print(f"{name:>7}: {value:7.2f} ms forward+backward  ({result['over_bmm'][name]:.2f}× bmm)")
    losses = time_losses(args.frames, args.repeats)
    result["losses_ms_forward_backward"] = losses
    result["losses_autograd_over_fused"] = {
        precision: losses[f"autograd_{precision}"] / losses[f"fused_{precision}"]
        for precision in ("bf16", "fp32")}
    for precision, ratio in result["losses_autograd_over_fused"].items():
        print(f"mix + both losses, {precision} decoder outputs: fused "
              f"{losses[f'fused_{precision}']:.1f} ms, autograd "
              f"{losses[f'autograd_{precision}']:.1f} ms ({ratio:.2f}×)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
