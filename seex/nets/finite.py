"""Finding non-finite values in a model: a fused check of all its weights after each optimiser
step, and, where an output is not finite although the weights are, the first module whose
forward pass produced it.

:func:`all_finite` is what the training loop runs over every floating-point parameter and
buffer after every update: one sum per tensor, stacked into one reduction, and one
synchronisation (NaN and infinity propagate through a sum; a max-norm, which cannot overflow,
is several times slower on a CPU). ``bench/finite.py`` measures it against an update. The
other functions run only once a check failed, to name what diverged.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from typing import Any

import torch
from torch import Tensor, nn


def floating_tensors(module: nn.Module) -> list[Tensor]:
    """Every floating-point parameter and buffer of ``module``."""
    found = [*module.parameters(), *module.buffers()]
    return [t for t in found if t.is_floating_point()]


@torch.no_grad()
def all_finite(tensors: list[Tensor]) -> bool:
    """Whether every value of ``tensors`` is finite: one sum per tensor (in fp32), stacked and
    checked at once, one synchronisation. A NaN or an infinity makes its sum non-finite; a sum
    of finite values overflows only beyond 3e38, and then each tensor is checked exactly."""
    if not tensors:
        return True
    if bool(torch.stack([t.sum(dtype=torch.float32) for t in tensors]).isfinite().all()):
        return True
    return all(bool(t.isfinite().all()) for t in tensors)


def weights_finite(module: nn.Module) -> bool:
    """Whether every parameter and floating-point buffer of ``module`` is finite."""
    return all_finite(floating_tensors(module))


def first_nonfinite_output(module: nn.Module, call: Callable[[], Any]) -> tuple[str, bool] | None:
    """Run ``call`` with every submodule of ``module`` watched; the first (innermost, earliest)
    submodule whose output is not finite, and whether its inputs were finite; ``None`` if all
    outputs were. An error that ``call`` raises on the way (a distribution refusing NaN
    parameters) ends the pass: what was found before it is the answer (``None`` if nothing
    was: the caller reports the rest of what it knows instead of this error)."""
    found: list[tuple[str, bool]] = []

    def watch(name: str):
        def hook(_module, inputs, output):
            if not found and not _finite(output):
                found.append((name, _finite(inputs)))
        return hook

    handles = [sub.register_forward_hook(watch(name)) for name, sub in module.named_modules()
               if name]
    try:
        with torch.no_grad():
            call()
    except Exception:  # noqa: BLE001, S110 - a diagnosis of a model already known broken
        pass
    finally:
        for handle in handles:
            handle.remove()
    return found[0] if found else None


def _finite(value: Any) -> bool:
    return all(bool(t.isfinite().all()) for t in _tensors(value) if t.is_floating_point())


def _tensors(value: Any) -> Iterator[Tensor]:
    """The tensors in a module's inputs or outputs (tensors, sequences, dicts, dataclasses)."""
    if isinstance(value, Tensor):
        yield value
    elif isinstance(value, list | tuple):
        for item in value:
            yield from _tensors(item)
    elif isinstance(value, dict):
        for item in value.values():
            yield from _tensors(item)
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for field in dataclasses.fields(value):
            yield from _tensors(getattr(value, field.name))
