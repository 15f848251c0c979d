"""SeeX's mask mixing: the 1×1 channel contraction four ways (a benchmark, not a test).

The mask-mixing model applies a ``[3, 6]`` weight over the channels of both branches' mask
logits ``[M, 3, 64, 64]`` (``M = B·T`` frames). The FLOPs are trivial; what costs is how the
contraction is laid out. Times forward + backward (the world model's update does both) of:

* ``bmm``: what seex uses (``seex.world_model.separated._channel_matmul``): one batched matmul
  of the weight, expanded without a copy, with ``[M, 3, H·W]``;
* ``matmul``: ``torch.matmul(weight, x)`` with the 2-D weight, which folds ``x`` into
  ``[M·H·W, 3]`` (a transposed copy and an ``[N, 3] @ [3, 3]`` GEMM);
* ``einsum``: ``einsum("oc,mchw->mohw")``;
* ``conv2d``: a 1×1 convolution of the concatenated 6 channels (what the paper describes).

All four give the same numbers (checked here); the ratios are each one's time over ``bmm``'s,
measured in this one process.

    python bench/mix.py --frames 256 --threads 1
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch
import torch.nn.functional as F

from seex.world_model.separated import _channel_matmul


def variants() -> dict:
    """name → function ``(endo, exo, weight [3, 6], bias [3]) → logits [M, 3, 64, 64]``."""

    def by(contract):
        return lambda endo, exo, w, b: (contract(w[:, :3], endo) + contract(w[:, 3:], exo)
                                        + b[:, None, None])

    def matmul(w, x):
        flat = x.reshape(x.shape[0], 3, -1)
        return torch.matmul(w, flat).reshape(x.shape[0], w.shape[0], *x.shape[-2:])

    return {"bmm": by(_channel_matmul), "matmul": by(matmul),
            "einsum": by(lambda w, x: torch.einsum("oc,mchw->mohw", w, x)),
            "conv2d": lambda endo, exo, w, b: F.conv2d(torch.cat([endo, exo], 1),
                                                       w[:, :, None, None], b)}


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
    reference = None
    ms = {}
    for name, function in variants().items():
        logits = function(endo, exo, weight, bias)
        if reference is None:
            reference = logits.detach()
        torch.testing.assert_close(logits.detach(), reference, rtol=1e-4, atol=1e-4)
        logits.backward(grad)  # warm-up
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            function(endo, exo, weight, bias).backward(grad)
            times.append((time.perf_counter() - start) * 1e3)
        ms[name] = statistics.median(times)
    result = {"frames": args.frames, "threads": args.threads, "torch": torch.__version__,
              "ms_forward_backward": ms,
              "over_bmm": {name: value / ms["bmm"] for name, value in ms.items()}}
    for name, value in ms.items():
        print(f"{name:>7}: {value:7.2f} ms forward+backward  ({result['over_bmm'][name]:.2f}× bmm)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
