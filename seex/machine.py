"""What the machine computes natively, the precision ``auto`` resolves to, and its description.

Precision. ``precision=auto`` (the default) is bf16 where the device computes bf16 natively and
fp32 elsewhere:

* CUDA: :func:`torch.cuda.is_bf16_supported` (Ampere and newer);
* CPU: oneDNN's native bf16 instructions, AVX512-BF16 or AMX (what
  ``torch.cpu._is_avx512_bf16_supported`` / ``_is_amx_tile_supported`` report), unless PyTorch's
  or oneDNN's kernels are restricted below them (``ATEN_CPU_CAPABILITY`` below ``avx512``,
  ``ONEDNN_MAX_CPU_ISA`` below ``AVX512_CORE_BF16``).

Measured (docs/benchmarks.md, ``bench/update.py``): on a CPU without native bf16 (AVX2 only, a
2-core AMD EPYC) a ``small`` SeeX update under bf16 autocast is 13× slower than in fp32 — the
convolutions and matmuls fall back to converting kernels. fp16 with a gradient scaler stays a
CUDA-only choice, never chosen by ``auto``.

Description. :func:`describe` names the machine every measured number was taken on: the CPU
model (lscpu's "Model name"), the cores this process may use, the native-bf16 flag, the CUDA
device when there is one, the torch and seex versions and seex's git commit. Benchmarks write
it into their JSON, runs into the first record of ``metrics.jsonl``, and ``seex --version``
prints it.
"""

from __future__ import annotations

import functools
import os
import platform
import subprocess
from importlib import metadata

from seex.errors import SeexError

PRECISIONS = ("auto", "fp32", "bf16", "fp16")
#: The slowdown of bf16 autocast over fp32 measured on a CPU without native bf16 (``small``
#: SeeX update, docs/benchmarks.md): what the warning for an explicit ``precision=bf16`` says.
CPU_EMULATED_BF16_SLOWDOWN = "about 10-14x"
#: ``ONEDNN_MAX_CPU_ISA`` values (prefixes) that still allow oneDNN's native bf16 kernels.
_BF16_ISAS = ("ALL", "DEFAULT", "AVX512_CORE_BF16", "AVX512_CORE_FP16", "AVX512_CORE_AMX",
              "AVX10")


def cpu_model() -> str:
    """The CPU's model name as lscpu prints it ("Model name"), else ``/proc/cpuinfo``'s, else
    :func:`platform.processor`."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10,
                             env={**os.environ, "LC_ALL": "C"}).stdout
    except (OSError, subprocess.SubprocessError):
        out = ""
    for line in out.splitlines():
        if line.strip().startswith("Model name:"):
            return line.split(":", 1)[1].strip()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def cpu_native_bf16() -> bool:
    """Whether this CPU computes bf16 natively (AVX512-BF16 or AMX) and PyTorch and oneDNN may
    use those instructions (no ``ATEN_CPU_CAPABILITY`` / ``ONEDNN_MAX_CPU_ISA`` restriction)."""
    import torch

    hardware = torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()
    aten = torch.backends.cpu.get_cpu_capability().upper().startswith("AVX512")
    isa = os.environ.get("ONEDNN_MAX_CPU_ISA", "ALL").upper()
    onednn = isa.startswith(_BF16_ISAS)
    return bool(hardware and aten and onednn)


def native_bf16(device) -> bool:
    """Whether ``device`` (a torch device or its name) computes bf16 natively."""
    import torch

    device = torch.device(device)
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported(including_emulation=False))
    if device.type == "cpu":
        return cpu_native_bf16()
    return False


def resolve_precision(precision: str, device) -> tuple[str, str]:
    """``(precision, reason)``: ``auto`` resolved for ``device``, any other value as given.

    Raises:
        SeexError: an unknown precision, or fp16 on a device that is not CUDA.
    """
    import torch

    if precision not in PRECISIONS:
        raise SeexError(f"precision={precision!r} is not one of {list(PRECISIONS)}")
    device = torch.device(device)
    where = _device_name(device)
    native = native_bf16(device)
    if precision == "fp16" and device.type != "cuda":
        raise SeexError("precision=fp16 needs a CUDA device (it adds a gradient scaler); use "
                        "auto, bf16 or fp32 on a CPU")
    if precision != "auto":
        return precision, f"given; {where} {'has' if native else 'has no'} native bf16"
    if native:
        return "bf16", f"auto: {where} computes bf16 natively"
    slower = (f"; bf16 is measured {CPU_EMULATED_BF16_SLOWDOWN} slower than fp32 there"
              if device.type == "cpu" else "")
    return "fp32", f"auto: {where} has no native bf16{slower}"


def slow_precision_warning(precision: str, device) -> str | None:
    """The warning for bf16 asked for explicitly on a CPU that only emulates it, else None."""
    import torch

    device = torch.device(device)
    if precision == "bf16" and device.type == "cpu" and not cpu_native_bf16():
        return (f"precision=bf16 on a CPU without native bf16 ({cpu_model()}): measured to be "
                f"{CPU_EMULATED_BF16_SLOWDOWN} slower than fp32 there; precision=auto picks fp32")
    return None


def _device_name(device) -> str:
    import torch

    if device.type == "cuda":
        return f"the GPU {torch.cuda.get_device_name(device)}"
    return f"the CPU {cpu_model()}"


def source_commit(root: str | os.PathLike | None = None) -> str:
    """The git commit of the checkout seex runs from: 40 hex digits, ``-dirty`` appended when
    tracked files differ from it; ``"unknown"`` when seex is not run from a git checkout of its
    own (an installed package, an archive, no git), never an error.

    Args:
        root: the folder that holds the ``seex`` package (default: this one's).
    """
    from pathlib import Path

    root = Path(root or Path(__file__).resolve().parent.parent).resolve()

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                                  text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    found = git("rev-parse", "--show-toplevel", "HEAD")
    lines = found.splitlines() if found else []
    if len(lines) != 2 or Path(lines[0]).resolve() != root:  # none, or another project's
        return "unknown"
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return lines[1] + ("-dirty" if dirty else "")


@functools.cache
def describe(device: str = "cpu") -> dict:
    """The machine measurements are taken on (JSON-ready): CPU model, cores, native bf16 on the
    CPU (and on ``device`` if it is CUDA), torch's CPU kernel level, torch, seex and Python
    versions, and seex's git commit (:func:`source_commit`)."""
    import torch

    info = {"cpu": cpu_model(), "cores": cores(), "cpu_native_bf16": cpu_native_bf16(),
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "torch": torch.__version__, "seex": metadata.version("seex"),
            "commit": source_commit(), "python": platform.python_version()}
    if torch.device(device).type == "cuda":
        info |= {"gpu": torch.cuda.get_device_name(device),
                 "gpu_native_bf16": native_bf16(device)}
    return info


def summary(info: dict | None = None) -> str:
    """One line of :func:`describe`: ``AMD EPYC, 2 cores, no native bf16, torch 2.13.0+cpu``."""
    info = info or describe()
    bf16 = "native bf16" if info["cpu_native_bf16"] else "no native bf16"
    gpu = f"; {info['gpu']}" if "gpu" in info else ""
    return f"{info['cpu']}, {info['cores']} cores, {bf16}, torch {info['torch']}{gpu}"
