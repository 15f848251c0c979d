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


def machine_info() -> dict[str, Any]:
    """Where a benchmark ran, for its JSON: the CPU (``lscpu``'s "Model name"), its cores,
    whether oneDNN has native bf16 kernels for it, torch's threads and version (and the GPU, if
    one is visible)."""
    import os
    import subprocess

    cpu = "unknown"
    try:
        listing = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        cpu = next(line.split(":", 1)[1].strip() for line in listing.splitlines()
                   if line.startswith("Model name"))
    except (OSError, subprocess.CalledProcessError, StopIteration):
        pass
    info = {"cpu": cpu, "cores": os.cpu_count(),
            "mkldnn_bf16": bool(torch.ops.mkldnn._is_mkldnn_bf16_supported()),
            "torch_threads": torch.get_num_threads(), "torch": torch.__version__}
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name()
    return info
