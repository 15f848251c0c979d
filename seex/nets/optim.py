"""Optimiser wrapper (Adam + gradient clipping + optional fp16 scaler) and parameter freezing.

A step whose loss or gradient norm is not finite is not applied: Adam's moments and the
weights stay as they were, and the step reports ``<name>/nonfinite`` = 1 (0 otherwise); the
training loop counts them and stops a run that keeps producing them. Checking costs one
device synchronisation per step.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor, nn

if TYPE_CHECKING:
    from seex.nets.config import OptimConfig


class Optimizer:
    """Adam with weight decay and global-norm clipping for one group of parameters.

    The weight decay is URLB-pixels' (``agent/dreamer_utils.py``, ``Optimizer``): after the
    gradients are clipped, every parameter is multiplied by ``1 - weight_decay`` and then Adam
    steps, decoupled from the gradient and not scaled by the learning rate. (Adam's own
    ``weight_decay`` adds ``weight_decay · w`` to the gradient instead, which Adam normalises: a
    parameter without a gradient, such as the prior head while the KL is below its free nats,
    would move by the whole learning rate towards zero at every step.)

    Args:
        name: metric namespace (e.g. ``"wm"``, ``"actor"``).
        parameters: what it optimises.
        lr: learning rate.
        eps: Adam epsilon.
        clip: maximum global gradient norm.
        weight_decay: the fraction every parameter shrinks by at each step (see above).
        scaler: a ``torch.amp.GradScaler`` for fp16 training, else ``None``.
        nan_from: a test hook: from its ``nan_from``-th step in this process on (1 = the
            first), the loss is multiplied by NaN before the backward pass; 0 = never.
    """

    def __init__(self, name: str, parameters: Iterable[nn.Parameter], lr: float, eps: float,
                 clip: float, weight_decay: float, scaler: Any = None, nan_from: int = 0):
        self.name = name
        self.parameters = [p for p in parameters if p.requires_grad]
        self.adam = torch.optim.Adam(self.parameters, lr=lr, eps=eps,
                                     fused=fused_adam(self.parameters))
        self.clip, self.scaler, self.weight_decay = clip, scaler, weight_decay
        self.steps, self.nan_from = 0, int(nan_from)

    @classmethod
    def from_config(cls, name: str, parameters: Iterable[nn.Parameter], config: OptimConfig,
                    lr: float, scaler: Any = None) -> Optimizer:
        """An optimiser with the Adam settings of ``config`` (``eps``, ``clip``,
        ``weight_decay``, the ``nan_loss`` test hook) at learning rate ``lr`` (one of
        ``config``'s ``*_lr``)."""
        nan_from = config.nan_loss_from if name in config.nan_loss else 0
        return cls(name, parameters, lr, config.eps, config.clip, config.weight_decay, scaler,
                   nan_from)

    def step(self, loss: Tensor) -> dict[str, Tensor]:
        """Backpropagate ``loss``, clip and step, unless the loss or the gradient norm is not
        finite; returns detached ``loss``, ``grad_norm`` and ``nonfinite`` (1: skipped)."""
        self.steps += 1
        if self.nan_from and self.steps >= self.nan_from:
            loss = loss * float("nan")
        self.adam.zero_grad(set_to_none=True)
        scaled = loss if self.scaler is None else self.scaler.scale(loss)
        scaled.backward()
        if self.scaler is not None:
            self.scaler.unscale_(self.adam)
        norm = nn.utils.clip_grad_norm_(self.parameters, self.clip, foreach=True)
        if self.scaler is None:
            finite = torch.isfinite(loss.detach()) & torch.isfinite(norm)
            if bool(finite):
                self._decay()
                self.adam.step()
        else:  # the scaler skips a step whose gradient overflowed, and lowers its scale
            finite = torch.isfinite(loss.detach())
            if bool(finite & torch.isfinite(norm)):
                self._decay()
            self.scaler.step(self.adam)
            self.scaler.update()
        return {f"{self.name}/loss": loss.detach(), f"{self.name}/grad_norm": norm.detach(),
                f"{self.name}/nonfinite": (~finite).float()}

    @torch.no_grad()
    def _decay(self) -> None:
        if self.weight_decay:
            torch._foreach_mul_(self.parameters, 1.0 - self.weight_decay)

    def state_dict(self) -> dict[str, Any]:
        """Adam's state (and the scaler's, if any)."""
        state = {"adam": self.adam.state_dict()}
        if self.scaler is not None:
            state["scaler"] = self.scaler.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (deep-copied: Adam would otherwise share the moment
        tensors with the optimiser the state came from), keeping this optimiser's kernel."""
        self.adam.load_state_dict(copy.deepcopy(state["adam"]))
        fused = fused_adam(self.parameters)  # not the saved flag: a snapshot may predate it
        for group in self.adam.param_groups:
            group["fused"] = fused
        if self.scaler is not None and "scaler" in state:
            self.scaler.load_state_dict(state["scaler"])


def fused_adam(parameters: list[nn.Parameter]) -> bool:
    """Whether Adam can use its fused kernel for these parameters (CPU or CUDA): one pass over
    all tensors per step instead of several ops per tensor. On a CPU the default is the
    per-tensor loop: 5.6× slower for SeeX's ``small`` world model (18.3 vs 3.3 ms a step)."""
    return bool(parameters) and all(p.device.type in ("cpu", "cuda") for p in parameters)


@contextmanager
def frozen(*modules: nn.Module) -> Iterator[None]:
    """Temporarily stop gradients into the parameters of ``modules`` (they still pass
    gradients through to their inputs): behaviour learning leaves the world model alone."""
    parameters = [p for m in modules for p in m.parameters() if p.requires_grad]
    for p in parameters:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in parameters:
            p.requires_grad_(True)
