"""Peak extra memory and time of the chunked kNN particle reward (APT, APS) — not a test.

At the ``paper`` preset the imagined batch holds ``M = 50 × 50 × 15 = 37,500`` reached states of
``D = 200`` deterministic dims. The reference's dense distance matrix needs ``M² × 4`` bytes
(5.2 GiB, plus the ``[M, M, D]`` broadcast of ``torch.norm`` in URLB); the chunked version's
blocks are sized by ``intrinsic.knn_memory_mb``. Checks equality with the dense computation
on a subset (``--check`` points) and reports the peak extra memory of the full-size call
(``bench/peak.py``; CUDA: allocator peak over what was allocated before; CPU: the peak
resident set ``VmHWM``, reset just before the call, over the resident set then). The time is
one call timed by ``torch.utils.benchmark.Timer`` (after its warm-up calls).

    python bench/knn.py                     # paper sizes
    python bench/knn.py --points 10000      # quicker on a CPU
    python bench/knn.py --points 300 --check 100 --dims 8 --k 4 --memory-mb 1   # a smoke run

Writes ``bench/results/knn.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import peak
import torch
from timing import machine
from torch.utils.benchmark import Timer

from seex.intrinsic.knn import dense_knn_distances, knn_distances


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=37_500, help="M (paper: 37,500)")
    parser.add_argument("--dims", type=int, default=200, help="D (paper deter: 200)")
    parser.add_argument("--k", type=int, default=12)
    parser.add_argument("--memory-mb", type=float, default=256.0, help="knn_memory_mb")
    parser.add_argument("--check", type=int, default=2000, help="points compared with dense")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--out", default="bench/results/knn.json")
    args = parser.parse_args()
    device = torch.device(args.device)
    generator = torch.Generator().manual_seed(0)
    x = torch.randn(args.points, args.dims, generator=generator).to(device)
    small = x[: args.check]
    error = (knn_distances(small, args.k, args.memory_mb / 64)
             - dense_knn_distances(small, args.k)).abs().max().item()
    peak.reset(device)
    before = peak.current_mb(device)
    seconds = Timer("knn_distances(x, k, memory)", num_threads=torch.get_num_threads(),
                    globals={"knn_distances": knn_distances, "x": x, "k": args.k,
                             "memory": args.memory_mb}).timeit(1).median
    extra = peak.peak_mb(device) - before
    dense_mb = args.points**2 * 4 / 2**20
    result = {"machine": machine(str(device)), "device": str(device), "points": args.points,
              "dims": args.dims, "k": args.k, "knn_memory_mb": args.memory_mb,
              "seconds": seconds, "peak_extra_mb": extra, "dense_matrix_mb": dense_mb,
              "max_abs_error_vs_dense": error, "checked_points": args.check}
    print(json.dumps(result, indent=1))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
