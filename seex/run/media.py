"""Reconstruction strips: rows of images (o, ô, ô+, ô−, m for SeeX; o, ô for one branch)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Row order of a strip; rows an agent does not produce are left out.
ROWS = ("obs", "recon", "endo", "exo", "exo_rec", "mask")


def strip_image(rows: dict[str, np.ndarray], columns: int = 10, gap: int = 2) -> np.ndarray:
    """Tile ``rows`` (name → uint8 ``[T, H, W, 3]``) into one uint8 image, ``columns`` steps wide.

    Rows are stacked in :data:`ROWS` order, then any others alphabetically; ``gap`` pixels of
    white separate the tiles.
    """
    names = [n for n in ROWS if n in rows] + sorted(set(rows) - set(ROWS))
    if not names:
        raise ValueError("nothing to draw: the strip has no rows")
    first = np.asarray(rows[names[0]])
    steps = min(columns, len(first))
    height, width = first.shape[1:3]
    out = np.full((len(names) * (height + gap) - gap, steps * (width + gap) - gap, 3), 255,
                  np.uint8)
    for r, name in enumerate(names):
        images = np.asarray(rows[name])
        if images.ndim == 3:  # a grey mask [T, H, W]
            images = np.repeat(images[..., None], 3, axis=-1)
        for t in range(steps):
            y, x = r * (height + gap), t * (width + gap)
            out[y:y + height, x:x + width] = images[t]
    return out


def write_strip(path: str | Path, rows: dict[str, np.ndarray], columns: int = 10) -> Path:
    """Write :func:`strip_image` of ``rows`` as a PNG at ``path`` (folders created)."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(strip_image(rows, columns)).save(path)
    return path
