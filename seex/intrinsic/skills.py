"""Skills of the skill-conditioned methods (DIAYN, APS): sampling, resampling, the fixed choice.

A skill plug-in sets ``skill_kind`` (``"one_hot"``: ``Z`` one-hot vectors, DIAYN;
``"sphere"``: uniform on the unit sphere of ``R^Z``, APS) and implements::

    update(data, output, skill [B, T, Z]) -> metrics
    reward(imagined, skill [N, Z]) -> [N, H]
    choose_skill(data, output, skill [B, T, Z]) -> Tensor [Z] | None   # from task data (FT)

Replay convention: ``skill[:, t]`` is the skill under which ``a_{t-1}`` (``action[:, t]``) was
taken — it is stored with the step, like the action — so it is paired with the state ``s_t``
that action led to; zeros (episode starts, steps stored before skills existed) are invalid.

The agent holds a :class:`Skills` (state-dict prefix ``skills.``): while acting, each
environment's skill is resampled at episode starts and every ``every`` agent steps; once a
skill is chosen from task data (the first ``update(reward="extrinsic")`` call, i.e. right after
fine-tuning's seed frames) it is used everywhere: acting, imagination, checkpoints.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

SKILL_KINDS = ("one_hot", "sphere")


def sample_skills(kind: str, size: int, count: int, device: torch.device | str) -> Tensor:
    """``count`` random skills ``[count, size]`` of ``kind``."""
    if kind == "one_hot":
        index = torch.randint(size, (count,), device=device)
        return nn.functional.one_hot(index, size).float()
    if kind == "sphere":
        return nn.functional.normalize(torch.randn(count, size, device=device), dim=-1)
    raise ValueError(f"skill kind {kind!r} is not one of {list(SKILL_KINDS)}")


def replay_extras(plugin: type | None, size: int) -> dict[str, tuple[tuple[int, ...], type]]:
    """What an agent stores in replay beside each step (:func:`seex.replay.step_layout`'s
    ``extras``): a skill method's skill, ``float32 [Z]``; nothing for the others."""
    if getattr(plugin, "skill_kind", None) is None:
        return {}
    return {"skill": ((int(size),), np.float32)}


def valid_skills(skill: Tensor) -> Tensor:
    """Which stored skills ``[..., Z]`` are real (non-zero) → bool ``[...]``."""
    return skill.abs().sum(-1) > 0


class Skills(nn.Module):
    """Skill sampling and the fixed skill chosen for fine-tuning.

    Args:
        kind: ``one_hot`` or ``sphere``.
        size: ``Z``.
        every: agent steps between resamples while acting.
    """

    def __init__(self, kind: str, size: int, every: int):
        super().__init__()
        self.kind, self.size, self.every = kind, size, max(int(every), 1)
        self.register_buffer("fixed", torch.zeros(size))
        self.register_buffer("chosen", torch.zeros((), dtype=torch.bool))

    def sample(self, count: int, device: torch.device | str) -> Tensor:
        """Random skills ``[count, Z]`` (or the chosen one, repeated)."""
        if bool(self.chosen):
            return self.fixed[None].expand(count, -1).clone()
        return sample_skills(self.kind, self.size, count, device)

    def advance(self, skill: Tensor, age: Tensor, is_first: Tensor) -> tuple[Tensor, Tensor]:
        """The skills ``[N, Z]`` for this step and their ages ``[N]`` (steps since sampled):
        resampled where an episode starts or ``every`` steps have passed."""
        renew = is_first | (age >= self.every)
        fresh = self.sample(skill.shape[0], skill.device)
        skill = torch.where(renew[:, None], fresh, skill)
        if bool(self.chosen):
            skill = fresh
        return skill, torch.where(renew, torch.ones_like(age), age + 1)

    def starts(self, skill: Tensor | None, shape: tuple[int, int],
               device: torch.device) -> Tensor:
        """Skills ``[B * T, Z]`` of imagination starts: the replay skill of each posterior
        state where valid, a fresh sample elsewhere (the chosen skill once there is one)."""
        fresh = self.sample(shape[0] * shape[1], device)
        if skill is None or bool(self.chosen):
            return fresh
        skill = skill.flatten(0, 1).to(device).float()
        return torch.where(valid_skills(skill)[:, None], skill, fresh)

    def choose(self, skill: Tensor | None) -> None:
        """Fix ``skill [Z]`` for the rest of the run (ignored when ``None``)."""
        if skill is not None:
            self.fixed.copy_(skill.detach().float())
            self.chosen.fill_(True)
