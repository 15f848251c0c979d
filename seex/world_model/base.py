"""What both world models share: the reward head, the loss assembly and imagination.

A world model is a set of named branches (``"endo"`` for the one-branch Dreamer; ``"endo"`` and
``"exo"`` for SeeX) plus a reward head on the endogenous features (``q(r_t | s⁺_t)``, eq. 9).
Subclasses say how images are reconstructed (:meth:`WorldModel.image_losses`).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from seex.nets import MLP
from seex.nets.distributions import gaussian_nll
from seex.types import Imagined, Observed, State, WorldModelOutput, check_shape

if TYPE_CHECKING:
    from seex.world_model.branch import Branch
    from seex.world_model.config import WorldModelConfig
    from seex.world_model.data import Batch


class WorldModel(nn.Module, abc.ABC):
    """Base of :class:`DreamerWorldModel` and :class:`SeparatedWorldModel`.

    Subclasses set ``self.endo`` (and ``self.exo``) and implement :meth:`image_losses` and
    :meth:`reconstruct`.

    Args:
        config: world-model sizes and loss weights.
        endo: the (endogenous or only) branch.
    """

    branches: tuple[str, ...] = ("endo",)

    def __init__(self, config: WorldModelConfig, endo: Branch):
        super().__init__()
        self.config = config
        self.endo = endo
        self.reward = MLP(endo.feat_size, 1, config.reward_layers, config.reward_units)
        if config.inverse_scale > 0:  # an extension, off by default (not in the paper)
            # it reads the endo encoder's embeddings, never the RSSM state: h_t was fed a_{t-1}
            self.inverse = MLP(2 * endo.encoder.outputs, endo.rssm.action_size,
                               config.reward_layers, config.reward_units)

    def branch(self, name: str) -> Branch:
        """The branch called ``name`` (``"endo"`` or ``"exo"``)."""
        return getattr(self, name)

    def observe(self, data: Batch) -> dict[str, Observed]:
        """Run every branch over the batch: ``{name: Observed [B, T]}``."""
        return {name: self.branch(name).observe(data) for name in self.branches}

    @abc.abstractmethod
    def image_losses(self, data: Batch, observed: dict[str, Observed],
                     update: int) -> tuple[dict[str, Tensor], dict[str, float],
                                           dict[str, Tensor]]:
        """Image terms: ``(losses, scales, metrics)``; implemented by subclasses."""

    def loss(self, data: Batch, use_reward: bool, update: int = 0) -> WorldModelOutput:
        """All loss terms of the world model on a batch.

        Args:
            data: the prepared batch ``[B, T, ...]``.
            use_reward: learn ``data.reward`` with the reward head (``wm/reward``); when false
                the reward is never read.
            update: index of this update (drives the Exo-Rec schedule).
        """
        observed = self.observe(data)
        losses, scales, metrics = self.image_losses(data, observed, update)
        for part, found in zip((losses, scales, metrics), self.latent_losses(data, observed),
                               strict=True):
            part |= found
        kl_scales = self.kl_scales(update)
        for name in self.branches:
            losses[f"wm/{name}/kl"], metrics[f"wm/{name}/kl_value"] = (
                self.branch(name).kl(observed[name]))
            scales[f"wm/{name}/kl"] = kl_scales[name]
        if use_reward:
            predicted = self.reward(observed["endo"].post.feat()).squeeze(-1)
            losses["wm/reward"] = 0.5 * (predicted.float() - data.reward).square().mean()
            scales["wm/reward"] = self.config.reward_scale
        if self.config.inverse_scale > 0:
            losses["wm/inverse"] = self.inverse_loss(data, observed["endo"].embed)
            scales["wm/inverse"] = self.config.inverse_scale
        if set(losses) != set(scales):
            raise RuntimeError(f"loss keys {sorted(losses)} differ from scales {sorted(scales)}")
        for key in [key for key, scale in scales.items() if scale == 0]:
            # a term weighted 0 (e.g. Exo-Rec with α = 0) is not part of the loss; its value
            # is still reported, as a metric
            metrics[f"{key}_unweighted"] = losses.pop(key).detach()
            del scales[key]
        total = sum(scales[key] * value for key, value in losses.items())
        return WorldModelOutput(observed, losses, scales, total, metrics)

    def latent_losses(self, data: Batch, observed: dict[str, Observed]
                      ) -> tuple[dict[str, Tensor], dict[str, float], dict[str, Tensor]]:
        """Terms on the latent states and embeddings beyond the KLs: ``(losses, scales,
        metrics)`` (none here; the separated model's exogeneity adversary and multi-step
        inverse term)."""
        return {}, {}, {}

    def inverse_loss(self, data: Batch, embed: Tensor) -> Tensor:
        """``wm/inverse``: ``½ ‖â_{t-1} - a_{t-1}‖²`` with ``â_{t-1} = I([e⁺_{t-1}, e⁺_t])`` on
        the endogenous encoder's embeddings ``e⁺ = E⁺(o)`` ``[B, T, E]``, averaged over the
        transitions inside episodes (a pair whose second step starts an episode has no
        action). It reads the embeddings, never the posterior features ``[h, z]``: ``h_t`` is
        computed from ``a_{t-1}``, so a head on it could read the action without looking at
        the images (and ``z_t``'s posterior reads ``h_t`` too). Its gradient reaches the endo
        encoder and the head only: E⁺ must hold whatever the actions changed between two
        frames. Under ``zero_actions`` the target is zero."""
        pairs = torch.cat([embed[:, :-1], embed[:, 1:]], -1)
        predicted = self.inverse(pairs).float()
        inside = (~data.is_first[:, 1:]).float()
        action = self.seen_actions(data)[:, 1:]
        error = 0.5 * (predicted - action).square().sum(-1)
        return (error * inside).sum() / inside.sum().clamp(min=1.0)

    def prewarm(self, sample: Callable[[], Batch]) -> dict[str, float]:
        """What this model trains on the seed frames before its first update, on the batches
        ``sample()`` draws; its metrics (``{}``: nothing, as in the paper)."""
        return {}

    def seen_actions(self, data: Batch) -> Tensor:
        """The actions ``[B, T, A]`` the world model's own heads and its open-loop rollout
        (:mod:`seex.world_model.openloop`) read: ``data.action``, or zeros under
        ``zero_actions`` (the control: the world model never sees an action; the RSSM zeroes
        its own input)."""
        if self.config.zero_actions:
            return torch.zeros_like(data.action)
        return data.action

    def kl_scales(self, update: int) -> dict[str, float]:
        """Weight of each branch's KL term at this update."""
        return {"endo": self.config.endo_kl_scale, "exo": self.config.exo_kl_scale}

    @staticmethod
    def nll(image: Tensor, mean: Tensor) -> Tensor:
        """Mean over ``[B, T]`` of ``-ln N(image; mean, 1)`` (without its constant)."""
        return gaussian_nll(image, mean, 3).mean()

    def imagine(self, start: dict[str, State], horizon: int,
                policy: Callable[[Tensor], Tensor], both: bool = False) -> Imagined:
        """Imagine ``horizon`` steps from every start state in the endogenous latent space.

        Args:
            start: ``{"endo": State [N]}`` (and ``"exo"`` when ``both``), gradient-stopped.
            horizon: ``H``.
            policy: maps policy features ``[N, F]`` to actions ``[N, A]`` (with gradients).
            both: also imagine ``s⁻`` with its own action-free prior and give the policy
                ``[s⁺, s⁻]`` (the both-branch ablation).

        Returns:
            :class:`Imagined` with states ``[N, H + 1]`` and actions ``[N, H, A]``.
        """
        exo = self.branch("exo").rssm.imagine(start["exo"], horizon)[0] if both else None
        step = iter(range(horizon))

        def act(state: State) -> Tensor:
            feat = state.feat()
            if exo is not None:
                h = next(step)
                feat = torch.cat([feat, exo.map(lambda x: x[:, h]).feat()], -1)
            return policy(feat.detach())

        endo, action = self.endo.rssm.imagine(start["endo"], horizon, act)
        return Imagined(endo=endo, action=action, exo=exo)

    def imagined_reward(self, imagined: Imagined) -> Tensor:
        """Extrinsic reward of each imagined transition, ``r̂(s⁺_{h+1})``: ``[N, H]``."""
        reward = self.reward(imagined.endo.feat()[:, 1:]).squeeze(-1).float()
        check_shape("imagined reward", reward, tuple(imagined.action.shape[:2]))
        return reward

    def start_reward(self, imagined: Imagined) -> Tensor:
        """Extrinsic reward of each imagined start state, ``r̂(s⁺_0)``: ``[N]`` (its λ-return
        counts it, as URLB-pixels' does)."""
        return self.reward(imagined.endo.feat()[:, 0]).squeeze(-1).float()

    def policy_feat_size(self, both: bool) -> int:
        """Size of the features the actor and critic read."""
        size = self.endo.feat_size
        return size + self.branch("exo").feat_size if both else size

    @abc.abstractmethod
    def reconstruct(self, data: Batch) -> dict[str, Tensor]:
        """Images ``[B, T, 3, S, S]`` decoded from the posteriors; by subclasses."""
