"""Checkpoints and snapshots: plain data written atomically, read with ``weights_only=True``.

A *checkpoint* (``run_dir/checkpoints/ckpt_<frame>.pt``) holds everything needed to continue a
run: agent and optimiser states, counters, RNG states, the logger position, the number of replay
episodes it covers, and the resolved config. The last two are kept. A *snapshot*
(``run_dir/snapshots/snapshot_<frame>.pt``) holds the agent and the config, to be fine-tuned or
evaluated. Nothing is pickled: only tensors, numbers, strings, lists and dicts.

Both are written whole or not at all (:func:`seex.files.write_atomic`), and only when every
floating-point tensor in them is finite: a run whose weights went NaN keeps its last good files.
"""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path
from typing import Any

import torch

from seex.errors import SeexError
from seex.files import write_atomic

_CKPT = re.compile(r"^ckpt_(\d+)\.pt$")
FORMAT = 1  # bump when the layout of the saved dicts changes


def save(data: dict[str, Any], path: str | Path) -> Path:
    """Write ``data`` to ``path`` atomically, after checking that its tensors are finite.

    Raises:
        SeexError: a floating-point tensor holds NaN or infinity (nothing is written).
        DiskFullError: the device is full (the previous file at ``path`` is kept).
    """
    path = Path(path)
    bad = nonfinite(data)
    if bad:
        raise SeexError(f"not writing {path}: {', '.join(bad[:3])} hold non-finite values; the "
                        "previous checkpoints and snapshots are kept (lower the learning rates "
                        "or check the inputs, then start a new run_dir)")
    buffer = io.BytesIO()
    torch.save({"format": FORMAT, **data}, buffer)
    return write_atomic(path, buffer.getbuffer())


def nonfinite(data: Any, prefix: str = "") -> list[str]:
    """Dotted keys of the floating-point tensors in nested dicts / lists that are not finite."""
    if isinstance(data, torch.Tensor):
        finite = not data.is_floating_point() or bool(torch.isfinite(data).all())
        return [] if finite else [prefix.rstrip(".") or "the tensor"]
    if isinstance(data, dict):
        items = data.items()
    elif isinstance(data, list | tuple):
        items = enumerate(data)
    else:
        return []
    return [key for name, value in items for key in nonfinite(value, f"{prefix}{name}.")]


def load(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint or snapshot; a missing, truncated or foreign file is a SeexError."""
    path = Path(path)
    if not path.is_file():
        raise SeexError(f"no such file: {path} (give the path of a .pt snapshot or checkpoint)")
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:
        kind = type(error).__name__
        raise SeexError(f"{path} is truncated or corrupted and cannot be read ({kind}); use "
                        "another snapshot or re-run the command that wrote it") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise SeexError(f"{path} is not a seex file of format {FORMAT}; it was written by another "
                        "program or another version of seex")
    return data


def checkpoints(directory: str | Path) -> list[Path]:
    """Checkpoint files in ``directory``, newest (highest frame) first."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in directory.iterdir() if (m := _CKPT.match(p.name))]
    return [p for _, p in sorted(found, reverse=True)]


def save_checkpoint(data: dict[str, Any], directory: str | Path, frame: int, keep: int = 2) -> Path:
    """Write ``ckpt_<frame>.pt`` and delete all but the ``keep`` newest checkpoints."""
    path = save(data, Path(directory) / f"ckpt_{frame}.pt")
    for old in checkpoints(directory)[keep:]:
        old.unlink(missing_ok=True)
    return path


def latest_checkpoint(directory: str | Path) -> dict[str, Any] | None:
    """The newest readable checkpoint; unreadable ones are reported and skipped.

    Raises:
        SeexError: when checkpoints exist but none of them can be read.
    """
    found = checkpoints(directory)
    for path in found:
        try:
            return load(path)
        except SeexError as error:
            print(f"seex: warning: {error}; trying the previous checkpoint", file=sys.stderr)
    if found:
        raise SeexError(f"no checkpoint in {directory} can be read ({', '.join(map(str, found))}); "
                        "delete the run directory to start again")
    return None
