"""Dimension glossary and the small containers that flow between the agent's parts.

Shapes are batch-major and use one vocabulary everywhere:

==========  ==================================================================================
``B``       sequences in a replay batch
``T``       time steps per sequence
``N``       imagination starts (``N = B * T``: every posterior state of the batch)
``H``       imagination horizon (a trajectory holds ``H + 1`` states: the start and ``H`` more)
``K``       ensemble heads of the intrinsic reward
``A``       action size (0 for the action-free exogenous branch)
``E``       encoder embedding size
``D``       deterministic (GRU) state size
``S, C``    stochastic state: ``S`` categorical variables with ``C`` classes each
``F``       feature size of a latent state, ``F = D + S * C``
==========  ==================================================================================

Images inside the agent are float, channels first, ``[..., 3, 64, 64]`` in ``[-0.5, 0.5]``;
batches from replay are ``uint8 [B, T, 64, 64, 3]`` (see ``docs/interfaces.md``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor


def check_shape(name: str, tensor: Tensor, expected: Sequence[int | None]) -> None:
    """Raise a ``ValueError`` quoting expected and actual shapes if they differ.

    Args:
        name: what the tensor is, for the message.
        tensor: the tensor to check.
        expected: the shape; ``None`` entries match any size.
    """
    actual = tuple(tensor.shape)
    matches = len(actual) == len(expected) and all(
        want is None or want == got for want, got in zip(expected, actual, strict=True))
    if not matches:
        shown = tuple("*" if size is None else size for size in expected)
        raise ValueError(f"{name}: expected shape {shown}, got {actual}")


@dataclass
class State:
    """A latent state of one RSSM; every field shares the leading dims ``[...]``.

    Attributes:
        deter: deterministic GRU state ``[..., D]``.
        stoch: one-hot sample of the stochastic state ``[..., S, C]`` (straight-through).
        logits: logits of the categorical distribution of ``stoch`` ``[..., S, C]``.
    """

    deter: Tensor
    stoch: Tensor
    logits: Tensor

    def feat(self) -> Tensor:
        """The feature vector ``[..., F]`` = deter ⊕ flattened stoch."""
        return torch.cat([self.deter, self.stoch.flatten(-2)], -1)

    def map(self, function: Callable[[Tensor], Tensor]) -> State:
        """Apply ``function`` to every field (indexing, reshaping, detaching, moving)."""
        return State(**{f.name: function(getattr(self, f.name)) for f in dataclasses.fields(self)})

    def detach(self) -> State:
        """The same state with gradients stopped."""
        return self.map(Tensor.detach)

    def flatten(self) -> State:
        """Merge the two leading dims: ``[B, T, ...]`` → ``[B * T, ...]``."""
        return self.map(lambda x: x.flatten(0, 1))

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The leading dims ``[...]``."""
        return tuple(self.deter.shape[:-1])

    @staticmethod
    def stack(states: Sequence[State], dim: int) -> State:
        """Stack states along a new dim (e.g. time: ``T`` states ``[B]`` → ``[B, T]``)."""
        names = [f.name for f in dataclasses.fields(State)]
        return State(**{n: torch.stack([getattr(s, n) for s in states], dim) for n in names})


@dataclass
class Observed:
    """What one branch infers from a sequence of observations.

    Attributes:
        embed: encoder embedding ``[B, T, E]``.
        post: posterior states ``[B, T]``.
        prior: prior states ``[B, T]`` (from the previous posterior and the action, if any).
    """

    embed: Tensor
    post: State
    prior: State


@dataclass
class Imagined:
    """A batch of imagined trajectories in the latent space the policy reads.

    Attributes:
        endo: endogenous (or single-branch) states ``[N, H + 1]``; index 0 is the start.
        action: actions ``[N, H, A]``; ``action[:, h]`` is taken in state ``h`` and leads to
            state ``h + 1``.
        exo: exogenous states ``[N, H + 1]`` imagined by the action-free prior, only when the
            policy reads both branches (``policy_input="both"``), else ``None``.
    """

    endo: State
    action: Tensor
    exo: State | None = None

    def policy_feat(self) -> Tensor:
        """The features the actor and the critic read ``[N, H + 1, F]`` (or ``F+ + F-``)."""
        if self.exo is None:
            return self.endo.feat()
        return torch.cat([self.endo.feat(), self.exo.feat()], -1)


@dataclass
class WorldModelOutput:
    """The result of one world-model loss evaluation.

    Attributes:
        observed: per branch (``"endo"``, and ``"exo"`` for SeeX) what it inferred ``[B, T]``.
        losses: unscaled loss terms (scalars), keyed like ``wm/endo/kl``.
        scales: the weight of every loss term; ``set(scales) == set(losses)``.
        total: ``sum(scales[k] * losses[k])``.
        metrics: extra scalars to log (detached).
    """

    observed: dict[str, Observed]
    losses: dict[str, Tensor]
    scales: dict[str, float]
    total: Tensor
    metrics: dict[str, Tensor]
