"""The disagreement reward of imagined states, blocked vs whole-tensor (a benchmark, not a test).

SeeX (and Plan2Explore) label every imagined transition with the variance of the ``K`` heads'
predicted next embeddings, averaged over the ``E`` dims: ``[K, N, E] → [N]`` with
``N = B·T·H`` imagined states (3840 at the ``small`` preset, 37 500 at ``paper``), forward and
backward (the actor's gradients flow through it). Times, with the predictions in bf16 (as under
autocast) and in fp32:

* ``blocked``: what seex uses (``seex.intrinsic.disagreement.disagreement``): the pass goes
  through blocks of ``BLOCK_ELEMENTS`` that stay in cache — widened to fp32, centred, the norm
  of each head's row, the centred block written back for the backward pass;
* ``whole``: the same steps, each on the whole ``[K, N, E]`` tensor (seex's version before);
* ``var``: ``predictions.float().var(0, unbiased=False).mean(-1)`` in autograd ops.

All three give the same values and gradients (checked here); the ratios are each one's time over
``blocked``'s, measured in this one process, the variants taking turns.

    python bench/disagreement.py --preset small --threads 1
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

import torch
from timing import interleaved_ms, machine

from seex.agent import load_agent_config
from seex.intrinsic.disagreement import _Disagreement, disagreement
from seex.memory import retain_freed_memory


class _Whole(_Disagreement):
    """The reference: the blocked pass's steps on the whole tensor (seex's backward)."""

    @staticmethod
    def forward(ctx, predictions, block):
        centred = predictions.to(torch.float32, copy=True, memory_format=torch.contiguous_format)
        centred.sub_(centred.mean(0))
        heads, dims = centred.shape[0], centred.shape[-1]
        reward = torch.linalg.vector_norm(centred, 2, dim=(0, -1)).square_().div_(
            (heads - 1) * dims)  # the sample variance, as seex's
        ctx.save_for_backward(centred.to(predictions.dtype).reshape(heads, -1, dims))
        ctx.shape = predictions.shape
        return reward


VARIANTS = {"blocked": disagreement, "whole": lambda p: _Whole.apply(p, 0),
            "var": lambda p: p.float().var(0).mean(-1)}


def sizes(preset: str, heads: int | None) -> tuple[int, int, int]:
    """``(K, N, E)`` of the intrinsic reward in imagination at a preset."""
    config = load_agent_config(preset, "seex", "walker")
    states = config.batch_size * config.batch_length * config.behavior.horizon
    return (heads or config.intrinsic.heads, states, 32 * config.world_model.encoder_depth)


def time_variants(shape: tuple[int, int, int], repeats: int) -> dict[str, float]:
    """ms forward and forward + backward of every variant, bf16 and fp32 predictions."""
    torch.manual_seed(0)
    base = torch.randn(*shape)
    upstream = torch.rand(shape[1])
    ms = {}
    for dtype, precision in ((torch.bfloat16, "bf16"), (torch.float32, "fp32")):
        predictions = base.to(dtype).requires_grad_()
        reference = VARIANTS["var"](predictions)
        (reference_grad,) = torch.autograd.grad(reference, predictions, upstream)
        for function in VARIANTS.values():  # same values and gradients
            value = function(predictions)
            torch.testing.assert_close(value.detach(), reference.detach(), rtol=1e-4, atol=1e-6)
            (grad,) = torch.autograd.grad(value, predictions, upstream)
            scale = float(reference_grad.abs().max())  # bf16: within its rounding of the largest
            torch.testing.assert_close(grad.float(), reference_grad.float(), rtol=1e-2,
                                       atol=1e-2 * scale)
        def forward(function, x=predictions):
            with torch.no_grad():
                function(x)

        def both(function, x=predictions):
            torch.autograd.grad(function(x), x, upstream)

        passes = {}  # the variants take turns (timing.interleaved_ms)
        for name, function in VARIANTS.items():
            passes[f"{name}_{precision}_forward"] = functools.partial(forward, function)
            passes[f"{name}_{precision}_forward_backward"] = functools.partial(both, function)
        ms |= interleaved_ms(passes, repeats)
    return ms


def main() -> None:
    """Time the variants at a preset's sizes, print and write the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", help="sizes of this agent preset")
    parser.add_argument("--heads", type=int, default=0, help="K (0 = the preset's)")
    parser.add_argument("--states", type=int, default=0, help="N (0 = the preset's B·T·H)")
    parser.add_argument("--repeats", type=int, default=10, help="timed passes (median)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--out", default="bench/results/disagreement.json", help="JSON file")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    retain_freed_memory()  # as in training (seex.memory)
    heads, states, dims = sizes(args.preset, args.heads or None)
    shape = (heads, args.states or states, dims)
    ms = time_variants(shape, args.repeats)
    ratios = {key.replace("_", "_over_blocked_", 1): value / ms["blocked" + key[key.index("_"):]]
              for key, value in ms.items() if not key.startswith("blocked")}
    result = {"machine": machine(),
              "preset": args.preset, "shape": list(shape), "threads": args.threads,
              "torch": torch.__version__, "ms": ms, "over_blocked": ratios}
    print(f"predictions [K, N, E] = {list(shape)} ({args.preset}), {args.threads} thread(s)")
    for precision in ("bf16", "fp32"):
        for part in ("forward", "forward_backward"):
            row = "  ".join(f"{name} {ms[f'{name}_{precision}_{part}']:7.2f} ms"
                            for name in VARIANTS)
            print(f"{precision} {part:>16}: {row}  (whole / blocked "
                  f"{ratios[f'whole_over_blocked_{precision}_{part}']:.2f}×)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
