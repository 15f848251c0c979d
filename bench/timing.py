"""Timing of single ops for the micro-benchmarks, on ``torch.utils.benchmark.Timer``.

The variants a benchmark compares take turns call by call, so the machine's drift (another
process, the CPU's clock) hits all alike; each timed call is one ``Timer.timeit(1)`` (which
warms the op up first and synchronises CUDA), and a variant's time is the median of its calls.
"""

from __future__ import annotations

import statistics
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
