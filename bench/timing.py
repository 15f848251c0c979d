"""Timing of single ops for the micro-benchmarks, on ``torch.utils.benchmark.Timer``.

The variants a benchmark compares take turns call by call, so the machine's drift (another
process, the CPU's clock) hits all alike; each timed call is one ``Timer.timeit(1)`` (which
warms the op up first and synchronises CUDA), and a variant's time is the median of its calls.
:func:`best_ms` is the time of one op alone at its best (the peaks of ``bench/roofline.py``):
one warm-up call, then the fastest of a few timed blocks.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import torch
from torch.utils.benchmark import Timer

from seex.machine import describe


def machine(device: str = "cpu") -> dict:
    """Where a benchmark ran, for its JSON: :func:`seex.machine.describe` (CPU model, cores,
    native bf16, torch) and this process's torch threads."""
    return {**describe(str(device)), "torch_threads": torch.get_num_threads()}


def interleaved_ms(functions: dict[str, Callable[[], Any]], repeats: int) -> dict[str, float]:
    """Median milliseconds of one call of each function over ``repeats`` turns."""
    threads = torch.get_num_threads()
    timers = {name: Timer("function()", globals={"function": function}, num_threads=threads)
              for name, function in functions.items()}
    times: dict[str, list[float]] = {name: [] for name in functions}
    for _ in range(repeats):
        for name, timer in timers.items():
            times[name].append(timer.timeit(1).median * 1e3)
    return {name: statistics.median(values) for name, values in times.items()}


def best_ms(function: Callable[[], Any], repeats: int = 2, device: str = "cpu",
            block_ms: float = 2.0) -> float:
    """Milliseconds of one call of ``function`` at its fastest: one warm-up call, then the
    fastest of ``repeats`` timed blocks, each of enough calls (at most 100) to last about
    ``block_ms`` (an op of a few microseconds is timed over many calls, a large one once);
    CUDA is synchronised around each block."""
    sync = torch.cuda.synchronize if torch.device(device).type == "cuda" else (lambda: None)
    sync()
    start = time.perf_counter()
    function()
    sync()
    warm_ms = (time.perf_counter() - start) * 1e3
    number = max(1, min(100, math.ceil(block_ms / max(warm_ms, 1e-3))))
    best = math.inf
    for _ in range(max(1, repeats)):
        sync()
        start = time.perf_counter()
        for _ in range(number):
            function()
        sync()
        best = min(best, (time.perf_counter() - start) * 1e3 / number)
    return best
