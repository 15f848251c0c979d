"""Test-wide settings: one intra-op thread per process.

The tests' networks are tiny; with two threads per process on a 2-core machine that also runs
rendering (llvmpipe) and subprocesses, torch's thread pool oversubscribes the cores and tiny ops
get tens of times slower. Subprocesses started by tests inherit the setting.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)
