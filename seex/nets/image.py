"""Image sizes the conv encoder and decoder (:mod:`seex.nets.conv`) support (light: no torch).

Both take square RGB images of side ``S``, a multiple of 8 from 48 on (64, URLB's, is the
default). The decoder's transposed convs (stride 2, kernels ``k, 5, 6, 6``) grow a ``1 × 1``
start to ``1 → k → 2k + 3 → 4k + 10 → 8k + 24``, so its first kernel is ``k = (S − 24) / 8``
(5 at 64); the encoder's 4 valid convs (kernel 4, stride 2) end at :func:`encoder_side` (2 at
64), the smallest side they take being 46.
"""

from __future__ import annotations

from seex.errors import SeexError

DEFAULT_SIZE = 64
SMALLEST_SIZE = 48
SIZE_STEP = 8


def check_image_size(size: int, name: str = "world_model.image_size") -> int:
    """The decoder's first kernel ``k`` for side ``size``; a :class:`SeexError` naming the
    supported sizes when there is none."""
    if isinstance(size, bool) or not isinstance(size, int) or size < SMALLEST_SIZE \
            or size % SIZE_STEP:
        raise SeexError(f"{name}={size!r} is not supported: the conv encoder and decoder take "
                        f"square images whose side is a multiple of {SIZE_STEP} from "
                        f"{SMALLEST_SIZE} on (48, 56, 64, 72, 80, 96, 128, ...); 64 is the "
                        f"environments' and the paper's")
    return (size - 24) // SIZE_STEP


def encoder_side(size: int) -> int:
    """Side of the encoder's last feature map for ``size × size`` images (2 at 64)."""
    for _ in range(4):
        size = (size - 4) // 2 + 1
    return size
