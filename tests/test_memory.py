"""Freed memory stays in the process (glibc), so repeated large allocations reuse pages; the
memory available is read from /proc/meminfo, a cgroup limit or os.sysconf."""

import os
import platform
import resource

import pytest
import torch

from seex import memory
from seex.memory import available_memory, retain_freed_memory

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


def _memory_files(tmp_path, monkeypatch, meminfo=None, cgroup=None):
    """Point :func:`available_memory` at files in ``tmp_path`` (``None``: missing)."""
    if meminfo is not None:
        (tmp_path / "meminfo").write_text(meminfo)
    monkeypatch.setattr(memory, "MEMINFO", str(tmp_path / "meminfo"))
    files = (str(tmp_path / "memory.max"), str(tmp_path / "memory.current"))
    if cgroup is not None:
        for path, text in zip(files, cgroup, strict=True):
            open(path, "w").write(text)
    monkeypatch.setattr(memory, "CGROUP_FILES", (files,))


MEMINFO = "MemTotal:       24000000 kB\nMemFree:  1000 kB\nMemAvailable:   20000000 kB\n"


def test_available_memory_reads_meminfo_then_a_lower_cgroup_limit(tmp_path, monkeypatch):
    _memory_files(tmp_path, monkeypatch, MEMINFO)
    assert available_memory() == (20000000 * 1024, f"MemAvailable in {tmp_path / 'meminfo'}")
    _memory_files(tmp_path, monkeypatch, MEMINFO, cgroup=("8000000000\n", "3000000000\n"))
    assert available_memory() == (5 * 10**9, "left under the cgroup limit in "
                                               f"{tmp_path / 'memory.max'}")
    _memory_files(tmp_path, monkeypatch, MEMINFO, cgroup=("max\n", "3000000000\n"))
    assert available_memory()[0] == 20000000 * 1024  # no limit


def test_available_memory_falls_back_to_sysconf_then_says_it_is_unknown(tmp_path, monkeypatch):
    _memory_files(tmp_path, monkeypatch)  # no /proc/meminfo, no cgroup (macOS, BSD)
    values = {"SC_AVPHYS_PAGES": 1000, "SC_PAGE_SIZE": 4096}
    monkeypatch.setattr(os, "sysconf", lambda name: values[name])
    assert available_memory() == (4096000, "free physical pages, os.sysconf")

    def missing(name):
        raise ValueError(f"unrecognized configuration name {name}")

    monkeypatch.setattr(os, "sysconf", missing)
    assert available_memory() == (None, "neither /proc/meminfo nor "
                                        "os.sysconf('SC_AVPHYS_PAGES') can be read here")
