"""Freed memory stays in the process (glibc), so repeated large allocations reuse pages."""

import platform
import resource

import pytest
import torch

from seex.memory import retain_freed_memory

glibc = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt only")


def faults_of(function) -> int:
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    function()
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before


@glibc
def test_a_freed_large_block_is_reused_without_page_faults():
    assert retain_freed_memory()

    def allocate():  # 64 MiB, above glibc's largest mmap threshold (32 MiB)
        torch.ones(16 * 2**20).sum()

    allocate()
    assert faults_of(allocate) < 1000  # 16 384 pages if the block were mapped afresh


@glibc
def test_glibc_defaults_can_be_kept(monkeypatch):
    monkeypatch.setenv("SEEX_GLIBC_DEFAULTS", "1")
    assert retain_freed_memory.__wrapped__() is False
