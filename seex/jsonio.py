"""The JSON files seex writes: result, summary and analysis files, and JSON-lines logs.

A JSON file is written atomically (:func:`seex.files.write_atomic`), so a reader never sees half
a result, and indented for people. A JSON-lines file holds one object a
line (``metrics.jsonl``, ``eval.jsonl``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from seex.files import space_checked, write_atomic


def write_json(path: str | Path, data: Any, allow_nan: bool = True) -> Path:
    """Write ``data`` as indented JSON at ``path`` (folders created, atomically).

    Args:
        allow_nan: write ``NaN`` / ``Infinity`` for non-finite floats; ``False`` makes them an
            error (strict JSON, for files read by other tools).
    """
    text = json.dumps(data, indent=1, allow_nan=allow_nan) + "\n"
    return write_atomic(path, text.encode())


def read_jsonl(path: str | Path) -> list[dict[str, Any]]:
    """Every object of a JSON-lines file (none if the file is missing)."""
    path = Path(path)
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def append_jsonl(path: str | Path, record: dict[str, Any]) -> None:
    """Add one object as a line at the end of a JSON-lines file (a full disk: one error line)."""
    line = json.dumps(record) + "\n"
    with space_checked(path, len(line)), open(path, "a", encoding="utf-8") as handle:
        handle.write(line)
