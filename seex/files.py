"""Files written whole or not at all, and the one-line error of a full disk.

Every file a run needs to read again (checkpoints, snapshots, replay episodes, the config, the
result and summary files) goes through :func:`write_atomic`: the bytes go to a temporary name in
the same folder, are flushed to the device (``fsync``) and only then renamed over the target, so
a reader — or a run resumed after a crash, a kill or a full disk — sees the previous file or the
new one, never half of one. A full disk (``ENOSPC``) becomes a :class:`DiskFullError` that names
the folder, the space the write needed and the space left; the temporary file is removed.

Light: the standard library only.
"""

from __future__ import annotations

import errno
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from seex.errors import SeexError


class DiskFullError(SeexError):
    """No space left on the device that holds a file being written."""


def write_atomic(path: str | Path, data: bytes | memoryview) -> Path:
    """Write ``data`` to ``path`` through a temporary file, ``fsync`` and a rename.

    Args:
        path: the target; its folder is created if missing.
        data: the whole content.

    Returns:
        ``path``.

    Raises:
        DiskFullError: the device is full (the target is as it was, no temporary file is left).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with space_checked(path, len(data)), open(temporary, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


@contextmanager
def space_checked(path: str | Path, size: int) -> Iterator[None]:
    """Turn a full disk while writing ``size`` bytes of ``path`` into a :class:`DiskFullError`."""
    try:
        yield
    except OSError as error:
        if error.errno != errno.ENOSPC:
            raise
        raise disk_full(Path(path), size) from None


def disk_full(path: Path, size: int) -> DiskFullError:
    """The error for a write of ``size`` bytes of ``path`` that found the device full."""
    folder = path.parent
    free = shutil.disk_usage(folder).free if folder.is_dir() else 0
    return DiskFullError(f"no space left on the device of {folder}: writing {path.name} needs "
                         f"{byte_size(size)}, {byte_size(free)} are free; free some space and "
                         "rerun the same command (a run resumes from its last checkpoint)")


def byte_size(count: int) -> str:
    """A byte count for people: ``812 B``, ``3.4 kB``, ``2.1 MB``, ``1.2 GB``."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if count >= scale:
            return f"{count / scale:.1f} {unit}"
    return f"{count} B"
