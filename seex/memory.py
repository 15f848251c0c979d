"""Keep freed memory in the process between updates (CPU training with glibc).

Every update of a world model allocates and frees the same activations, hundreds of MiB each
at the ``paper`` preset. By default glibc serves blocks above its mmap threshold (at most
32 MiB) with fresh ``mmap`` regions and unmaps them when freed, so each update touches
gigabytes of new, zero-filled pages: about a million page faults an update for SeeX at the
``paper`` sizes with a batch of 25 sequences (``bench/faults.py``). :func:`retain_freed_memory`
makes glibc serve every block from its heap and never trim it, so the same pages are reused
(from the third update on, 1 or 2 page faults). At ``paper`` on both cores SeeX's update goes
from 22.0 to 11.7 s and Dreamer's from 8.1 to 5.6 s (``bench/update.py``, with and without
``SEEX_GLIBC_DEFAULTS=1``; README "Updates").
The cost: the process keeps its peak resident memory between updates, and the kept heap
fragments (SeeX's peak at ``paper``: 5.6 → 7.5 GiB; at ``small`` no measurable change).

:func:`seex.agent.make_agent` calls it for agents on a CPU. Set ``SEEX_GLIBC_DEFAULTS=1`` to
keep glibc's defaults. Not glibc (macOS, musl): nothing to do.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os

M_TRIM_THRESHOLD = -1  # mallopt parameters (malloc.h)
M_MMAP_MAX = -4


@functools.cache
def retain_freed_memory() -> bool:
    """Serve all allocations from the heap and never trim it (glibc ``mallopt``); once per
    process. Returns whether the setting is in effect."""
    if os.environ.get("SEEX_GLIBC_DEFAULTS") == "1":
        return False
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    libc = ctypes.CDLL(name)
    if not hasattr(libc, "mallopt") or not hasattr(libc, "gnu_get_libc_version"):
        return False  # not glibc
    libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    trim = libc.mallopt(M_TRIM_THRESHOLD, -1)  # -1: never trim (mallopt(3))
    mmap = libc.mallopt(M_MMAP_MAX, 0)  # 0: never mmap
    return bool(trim and mmap)
