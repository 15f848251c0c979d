"""Test-wide settings.

One intra-op thread per process: the tests' networks are tiny; with two threads per process on a
2-core machine that also runs rendering (llvmpipe), subprocesses and, under ``pytest -n 2``
(``make test``), a second test worker, torch's thread pool oversubscribes the cores and tiny ops
get tens of times slower. Subprocesses started by tests inherit the setting.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)


def pytest_collection_modifyitems(config, items):
    """The files with slow tests first, then the rest (each group in collection order), so that
    under ``pytest -n 2`` the longest work starts at once and the short files fill the other
    worker."""
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: 0 if item.path in slow else 1)
