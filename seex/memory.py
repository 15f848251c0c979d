"""Memory: what the machine has available (:func:`available_memory`, which a run's replay is
checked against before the first frame), and keeping freed memory in the process between
updates (CPU training with glibc, :func:`retain_freed_memory`).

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


#: Where :func:`available_memory` reads, in order (a cgroup's limit counts where it is lower).
MEMINFO = "/proc/meminfo"
CGROUP_FILES = (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),  # cgroup v2
                ("/sys/fs/cgroup/memory/memory.limit_in_bytes",  # cgroup v1
                 "/sys/fs/cgroup/memory/memory.usage_in_bytes"))


def available_memory() -> tuple[int | None, str]:
    """The bytes of memory a new allocation can get now without swapping, and where the number
    comes from.

    Linux: ``MemAvailable`` of ``/proc/meminfo`` (free memory plus the page cache and buffers
    the kernel can drop), or what is left under the process's cgroup limit (a SLURM job, a
    container) where that is lower. Elsewhere: the free physical pages (``os.sysconf``), which
    leave the file cache out. ``(None, reason)`` where neither can be read.
    """
    found = _meminfo_available()
    for limit_file, usage_file in CGROUP_FILES:
        left = _cgroup_left(limit_file, usage_file)
        if left is not None and (found is None or left < found[0]):
            found = (left, f"left under the cgroup limit in {limit_file}")
    if found is not None:
        return found
    try:
        pages, size = os.sysconf("SC_AVPHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None, "neither /proc/meminfo nor os.sysconf('SC_AVPHYS_PAGES') can be read here"
    return pages * size, "free physical pages, os.sysconf"


def _meminfo_available() -> tuple[int, str] | None:
    try:
        with open(MEMINFO) as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024, f"MemAvailable in {MEMINFO}"
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_left(limit_file: str, usage_file: str) -> int | None:
    """A cgroup's limit less its usage, or None (no such cgroup file, or no limit: ``max``,
    or v1's "unlimited", a number near 2**63)."""
    try:
        with open(limit_file) as limit, open(usage_file) as usage:
            text, used = limit.read().strip(), int(usage.read().strip())
    except (OSError, ValueError):
        return None
    if not text.isdigit() or int(text) >= 2**60:
        return None
    return max(int(text) - used, 0)

