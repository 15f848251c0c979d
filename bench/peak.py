"""Peak memory of one measured block, for the benchmarks (imported by them as ``peak``).

CPU (Linux): :func:`reset` runs ``malloc_trim(0)`` (freed heap goes back to the system) and
writes ``5`` to ``/proc/self/clear_refs``, which resets the process's peak resident set
``VmHWM`` to its current resident set; :func:`peak_mb` then reads ``VmHWM`` from
``/proc/self/status``. So each block's peak is measured on its own in one process, not the
monotone maximum of everything that ran before. Where ``/proc`` is missing (not Linux) it falls
back to ``getrusage``'s maximum resident set, which never goes down (``source`` says which).

CUDA: the allocator's peak since ``torch.cuda.reset_peak_memory_stats``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import resource
from pathlib import Path

import torch

STATUS, CLEAR_REFS = Path("/proc/self/status"), Path("/proc/self/clear_refs")


def reset(device: torch.device | str) -> str:
    """Start a new peak for ``device``; returns how :func:`peak_mb` will measure it."""
    device = torch.device(device)
    gc.collect()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats(device)
        return "cuda max_memory_allocated"
    _malloc_trim()
    try:
        CLEAR_REFS.write_text("5")
    except OSError:
        return "ru_maxrss (monotone: VmHWM could not be reset)"
    return "VmHWM"


def peak_mb(device: torch.device | str) -> float:
    """Peak memory (MiB) since :func:`reset`: CUDA allocator peak, else the peak resident set."""
    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
        return torch.cuda.max_memory_allocated(device) / 2**20
    return _status_mb("VmHWM") or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def current_mb(device: torch.device | str) -> float:
    """Memory in use now (MiB): CUDA allocated bytes, else the resident set ``VmRSS`` (without
    ``/proc``: the maximum resident set, so that ``peak_mb() - current_mb()`` is its growth)."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.memory_allocated(device) / 2**20
    return _status_mb("VmRSS") or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _status_mb(field: str) -> float | None:
    """A ``kB`` line of ``/proc/self/status`` in MiB, or ``None`` where there is none."""
    try:
        lines = STATUS.read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    return None


def _malloc_trim() -> None:
    """Give freed heap memory back to the system (glibc only; a no-op elsewhere)."""
    name = ctypes.util.find_library("c")
    try:
        trim = ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):
        trim = None
    if trim is not None:
        trim(0)
