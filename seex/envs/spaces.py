"""Spaces and action checking shared by every seex environment (NumPy and gymnasium only)."""

import numpy as np
from gymnasium import spaces

from seex.envs.errors import ActionError

IMAGE_SIZE = 64
IMAGE_SHAPE = (IMAGE_SIZE, IMAGE_SIZE, 3)
MASK_SHAPE = (IMAGE_SIZE, IMAGE_SIZE)
_BOUND_SLACK = 1e-5


def action_space(dim: int) -> spaces.Box:
    """The normalised action space ``Box(-1, 1, (dim,), float32)``."""
    return spaces.Box(-1.0, 1.0, (dim,), np.float32)


def observation_space() -> spaces.Dict:
    """``Dict(image=Box(0, 255, (64, 64, 3), uint8))``."""
    return spaces.Dict({"image": spaces.Box(0, 255, IMAGE_SHAPE, np.uint8)})


def check_action(action, space: spaces.Box) -> np.ndarray:
    """Validate an agent action against ``space`` and return it as float32.

    Values within 1e-5 of a bound are accepted and clipped (float rounding).

    Args:
        action: array-like of shape ``space.shape``.
        space: the env's action space.

    Returns:
        np.float32 array of shape ``space.shape``, inside the bounds.

    Raises:
        ActionError: wrong shape, non-finite values, or values outside the bounds; the message
            names the expected shape and bounds.
    """
    bounds = f"[{space.low.min():g}, {space.high.max():g}]"
    expected = f"expected shape {space.shape} with values in {bounds}"
    try:
        array = np.asarray(action, dtype=np.float32)
    except (TypeError, ValueError) as error:
        raise ActionError(f"action is not numeric ({error}); {expected}") from None
    if array.shape != space.shape:
        raise ActionError(f"action has shape {array.shape}; {expected}")
    if not np.all(np.isfinite(array)):
        raise ActionError(f"action has non-finite values {array}; {expected}")
    low, high = space.low - _BOUND_SLACK, space.high + _BOUND_SLACK
    if np.any(array < low) or np.any(array > high):
        raise ActionError(
            f"action out of bounds (min {array.min():g}, max {array.max():g}); {expected}"
        )
    return np.clip(array, space.low, space.high)
