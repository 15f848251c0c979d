"""The actor-critic trained in imagination (DreamerV2, ``actor_grad: dynamics`` by default).

From every posterior state of the batch (gradient-stopped), imagine ``H`` steps with the actor
in the endogenous latent space; label transitions with a reward (intrinsic or the reward head);
compute λ-returns bootstrapped by a slow target critic; then, as URLB-pixels' ``ActorCritic``
(``agent/dreamer.py``: its ``target``, ``actor_loss`` and ``critic_loss``), with ``ρ_h`` the
reward of state ``h`` (:func:`~seex.behavior.returns.state_rewards`) and ``R_h`` the λ-return
of state ``h`` (``h = 0 … H-1``):

* actor:  ``L = -mean_{h<H-1} γ^h [ R_{h+1} + η H(π(·|s_h)) ]``: the action taken in ``s_h``
  is scored by the return of the state it leads to, differentiated through the imagined
  dynamics into the actions (world-model parameters frozen); the last state's action leads
  only to the bootstrap state and is not trained;
* ``actor_grad=reinforce`` scores the taken action by the likelihood ratio instead,
  ``log π(sg(a_h) | sg(s_h)) · sg(R_{h+1} - v'(s_h))`` with the target critic ``v'`` as the
  baseline, and ``actor_grad=both`` weighs the two objectives ``mix`` and ``1 - mix``
  (DreamerV2's ``actor_grad: both`` and ``actor_grad_mix``, as the reference's ``actor_loss``
  computes them): the REINFORCE term needs no gradient through the dynamics, so it still
  moves an actor where the dynamics pass none (a disc pushed against a clipping wall);
* ``return_norm`` (DreamerV3's): both objectives are divided by ``max(1, P95 − P5)``, the
  spread of the λ-returns between their 5th and 95th percentiles, each percentile a running
  mean over updates (decay 0.99), so that one entropy weight ``η`` fits any reward scale;
* critic: ``L = mean_h γ^h ½ (v(sg(s_h)) - sg(R_h))²``; its target copy is refreshed after
  every ``target_every``-th update (after updates 0, 100, 200, …, as the reference).

Deliberate differences from the reference (``docs/parity.md``):

* the reference's ``actor_loss`` adds the entropy bonus to its λ-returns in place
  (``objective = target[1:]; objective += ent_scale * ent``), so its critic learns
  ``R_h + η H(π(s_{h-1}))`` for ``h ≥ 1``; here the critic learns the λ-returns (the same at
  ``η = 0``, every explorer's weight but DIAYN's);
* the critic's output layer starts at zero (``critic_init=zero``, DreamerV3's), so the first
  updates' actor does not climb a random critic's values; ``critic_init=random`` is the
  reference's PyTorch initialisation;
* the reference's slow critic is initialised on its own and copied from the critic after the
  first update, so its first update bootstraps from an independent random critic; here the
  target starts as a copy of the critic;
* the start state's reward ``ρ_0`` is the reward head's for the extrinsic reward and 0 for
  every intrinsic one (as the reference's Plan2Explore); the reference's LBS, APT, DIAYN and
  APS label the start state with their state reward too (it enters only the critic's target
  at the start states).

The actor and critic read ``s⁺`` only; ``policy_input="both"`` feeds ``[s⁺, s⁻]`` with ``s⁻``
imagined by the exogenous branch's own action-free prior (the paper's both-branch ablation).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from seex.behavior.returns import discount_weights, lambda_returns, state_rewards
from seex.errors import SeexError
from seex.nets import MLP
from seex.nets.distributions import TanhNormal, TruncNormal, action_entropy, saturated_share
from seex.nets.optim import Optimizer, frozen
from seex.types import Imagined, State

if TYPE_CHECKING:
    from seex.behavior.config import BehaviorConfig
    from seex.nets.config import OptimConfig
    from seex.world_model.base import WorldModel

_STD_OFFSET = 0.5413  # softplus⁻¹(1): the actor's std starts near 1 + min_std
#: An action component beyond this magnitude counts as saturated (at the bound of [-1, 1]).
SATURATED = 0.99


class Actor(nn.Module):
    """``π(a | feat)``: an MLP giving the mean and std of the actor's distribution.

    ``trunc_normal`` (the default, URLB-pixels' actor, ``configs/dreamer.yaml``: ``dist:
    trunc_normal, min_std: 0.1``): mean ``tanh(x)``, std ``2 sigmoid(y / 2) + min_std``,
    samples clipped to [-1, 1] with a straight-through gradient; its entropy is the Normal's,
    so its noise never vanishes. ``tanh_normal``: a Normal over pre-squash actions with mean
    ``5 tanh(x / 5)`` and std ``softplus(y + 0.54) + min_std``, squashed by ``tanh``
    (URLB-pixels' ``tanh_normal`` layer; its noise in action space shrinks as ``1 - a²`` once
    the actions saturate, and its entropy bonus is a one-sample estimate here, where the
    reference averages 100 samples). Both start with a std near 1.1.

    Args:
        inputs: feature size.
        action_size: ``A``.
        layers: hidden layers.
        units: hidden width.
        min_std: lower bound of the Normal's std.
        dist: ``tanh_normal`` or ``trunc_normal``.
    """

    DISTS = ("tanh_normal", "trunc_normal")

    def __init__(self, inputs: int, action_size: int, layers: int, units: int, min_std: float,
                 dist: str = "trunc_normal", init_std: float = 0.0):
        super().__init__()
        if dist not in self.DISTS:
            raise SeexError(f"agent.behavior.actor_dist={dist!r} is not one of "
                            f"{', '.join(self.DISTS)}")
        self.net = MLP(inputs, 2 * action_size, layers, units)
        self.min_std, self.dist = min_std, dist
        self.std_offset = 0.0  # the pre-activation offset that gives init_std at y = 0
        if init_std:
            if dist != "trunc_normal" or not min_std < init_std < 2.0 + min_std:
                raise SeexError(f"agent.behavior.actor_init_std={init_std} needs actor_dist="
                                f"trunc_normal and a value in ({min_std}, {2.0 + min_std})")
            self.std_offset = 2.0 * math.log((init_std - min_std) / (2.0 + min_std - init_std))

    def forward(self, feat: Tensor) -> TanhNormal | TruncNormal:
        """The action distribution for features ``[..., F]`` (event ``[..., A]``)."""
        mean, std = self.net(feat).float().chunk(2, -1)
        if self.dist == "trunc_normal":
            std = 2.0 * torch.sigmoid((std + self.std_offset) / 2.0) + self.min_std
            return TruncNormal(torch.tanh(mean), std)
        mean = 5.0 * torch.tanh(mean / 5.0)
        std = nn.functional.softplus(std + _STD_OFFSET) + self.min_std
        return TanhNormal(mean, std)


@dataclass
class Rollout:
    """Imagined trajectories with what the actor and critic losses read.

    Attributes:
        imagined: the trajectories, states ``[N, H + 1]``.
        feat: what the actor and critic read ``[N, H + 1, F]`` (with the skill, if any).
        reward: reward of each transition ``[N, H]``, as the reward function gave it.
        start_reward: reward of each start state ``[N]`` (``ρ_0``).
        entropy: the actor's entropy bonus in each state ``h`` it acted in ``[N, H]``.
        returns: λ-returns of the states ``0 … H-1`` ``[N, H]`` (see
            :func:`~seex.behavior.returns.lambda_returns`).
        policies: the actor's distribution in each state it acted in (``H`` of ``[N, A]``),
            for :func:`policy_metrics`.
    """

    imagined: Imagined
    feat: Tensor
    reward: Tensor
    start_reward: Tensor
    entropy: Tensor
    returns: Tensor
    policies: list[TanhNormal | TruncNormal] = field(default_factory=list)


#: ``behavior.actor_grad``'s values.
ACTOR_GRADS = ("dynamics", "reinforce", "both")


class ActorCritic(nn.Module):
    """Actor, critic and slow target critic, with their optimisers.

    Args:
        config: horizon, returns, sizes.
        optim: learning rates and Adam settings.
        feat_size: size of the features they read (``F⁺``, or ``F⁺ + F⁻`` for both).
        action_size: ``A``.
        both: read ``[s⁺, s⁻]`` instead of ``s⁺``.
        scaler: fp16 grad scaler or ``None``.
    """

    def __init__(self, config: BehaviorConfig, optim: OptimConfig, feat_size: int,
                 action_size: int, both: bool = False, scaler=None):
        super().__init__()
        self.config, self.both = config, both
        self.actor = Actor(feat_size, action_size, config.actor_layers, config.actor_units,
                           config.actor_min_std, config.actor_dist, config.actor_init_std)
        if config.actor_grad not in ACTOR_GRADS:
            raise SeexError(f"agent.behavior.actor_grad={config.actor_grad!r}: choose one of "
                            f"{', '.join(ACTOR_GRADS)}")
        if not 0.0 <= config.actor_grad_mix <= 1.0:
            raise SeexError(f"agent.behavior.actor_grad_mix={config.actor_grad_mix} is not a "
                            "weight: give a value in [0, 1]")
        self.critic = MLP(feat_size, 1, config.critic_layers, config.critic_units)
        if config.critic_init == "zero":
            nn.init.zeros_(self.critic.net[-1].weight)
            nn.init.zeros_(self.critic.net[-1].bias)
        elif config.critic_init != "random":
            raise SeexError(f"agent.behavior.critic_init={config.critic_init!r}: give random or "
                            "zero")
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))
        if config.return_norm:  # running 5th and 95th percentiles of the λ-returns
            self.register_buffer("return_percentiles", torch.zeros(2))
        self.actor_optimizer = Optimizer.from_config("actor", self.actor.parameters(), optim,
                                                     optim.actor_lr, scaler)
        self.critic_optimizer = Optimizer.from_config("critic", self.critic.parameters(), optim,
                                                      optim.critic_lr, scaler)

    def optimizers(self) -> dict[str, Optimizer]:
        """``{"actor": ..., "critic": ...}`` for checkpoints."""
        return {"actor": self.actor_optimizer, "critic": self.critic_optimizer}

    def update(self, world_model: WorldModel, start: dict[str, State],
               reward: Callable[[Imagined], Tensor],
               frozen_modules: tuple[nn.Module, ...] = (),
               skill: Tensor | None = None,
               start_reward: Callable[[Imagined], Tensor] | None = None) -> dict[str, Tensor]:
        """One actor and one critic step on trajectories imagined from ``start``.

        Args:
            world_model: provides imagination (its parameters receive no gradient).
            start: ``{"endo": State [N]}`` (and ``"exo"`` for both), gradient-stopped.
            reward: labels imagined transitions ``[N, H]`` (gradients flow through it to the
                states; its own parameters should be listed in ``frozen_modules``).
            frozen_modules: further modules whose parameters must not get gradients.
            skill: ``[N, Z]`` skill of each trajectory (DIAYN, APS): actor and critic read
                ``feat ⊕ skill``; ``None`` for the other methods.
            start_reward: the reward ``[N]`` of the start states (``ρ_0``; the reward head's
                for the extrinsic reward); ``None``: 0, as URLB-pixels' Plan2Explore gives
                them.

        Returns:
            detached scalar metrics under ``behavior/``, ``actor/`` (with the policy's
            :func:`policy_metrics`), ``critic/``.
        """
        with frozen(world_model, *frozen_modules):
            rollout = self.rollout(world_model, start, reward, skill, start_reward)
        metrics = self.actor_optimizer.step(self.actor_loss(rollout))
        critic_loss, predicted = self.critic_loss(rollout)
        metrics |= self.critic_optimizer.step(critic_loss)
        if int(self.updates) % self.config.target_every == 0:
            self.critic_target.load_state_dict(self.critic.state_dict())
        self.updates += 1
        metrics |= {"behavior/reward": rollout.reward.mean().detach(),
                    "behavior/return": rollout.returns.mean().detach(),
                    "behavior/entropy": rollout.entropy[:, :-1].mean().detach(),
                    "behavior/value": predicted.mean().detach()}
        return metrics | policy_metrics(rollout.policies)

    def rollout(self, world_model: WorldModel, start: dict[str, State],
                reward: Callable[[Imagined], Tensor], skill: Tensor | None = None,
                start_reward: Callable[[Imagined], Tensor] | None = None) -> Rollout:
        """Imagine ``H`` steps from ``start`` with the actor, label them and compute the
        λ-returns bootstrapped by the target critic (call inside :func:`frozen`)."""
        imagined, log_prob, policies = self._imagine(world_model, start, skill)
        feat = with_skill(imagined.policy_feat(), skill)
        rewards = reward(imagined).float()
        first = (start_reward(imagined).float() if start_reward is not None
                 else rewards.new_zeros(rewards.shape[0]))
        value = self.critic_target(feat).squeeze(-1).float()
        returns = lambda_returns(state_rewards(rewards, first), value, self.config.discount,
                                 self.config.return_lambda)
        return Rollout(imagined, feat, rewards, first, -log_prob, returns, policies)

    def actor_loss(self, rollout: Rollout) -> Tensor:
        """``-mean_{h<H-1} γ^h [J_h + η H(π(·|s_h))]`` with ``J_h`` the return ``R_{h+1}``
        (differentiable through the dynamics), the REINFORCE term, or their mix
        (``actor_grad``)."""
        config = self.config
        weight = discount_weights(config.horizon - 1, config.discount, rollout.feat.device)
        scale = self.return_scale(rollout.returns)
        objective = rollout.returns[:, 1:] / scale
        if config.actor_grad != "dynamics":
            feat = rollout.feat[:, :-2].detach()
            baseline = self.critic_target(feat).squeeze(-1).float()
            advantage = (objective - baseline / scale).detach()
            taken = rollout.imagined.action[:, :-1].detach().float()
            reinforce = self.actor(feat).log_prob(taken) * advantage
            mix = config.actor_grad_mix if config.actor_grad == "both" else 0.0
            objective = mix * objective + (1.0 - mix) * reinforce
        objective = objective + config.actor_entropy * rollout.entropy[:, :-1]
        return -(weight * objective).mean()

    def return_scale(self, returns: Tensor) -> Tensor | float:
        """Move the running percentiles towards this update's ``returns`` and give
        ``max(1, P95 − P5)`` of them; 1 without ``return_norm``."""
        if not self.config.return_norm:
            return 1.0
        quantiles = torch.quantile(returns.detach().float().flatten(),
                                   torch.tensor([0.05, 0.95], device=returns.device))
        self.return_percentiles.lerp_(quantiles, 0.01)
        low, high = self.return_percentiles
        return torch.clamp(high - low, min=1.0)

    def critic_loss(self, rollout: Rollout) -> tuple[Tensor, Tensor]:
        """``mean_h γ^h ½ (v(sg(s_h)) - sg(R_h))²`` and the predicted values ``[N, H]``."""
        weight = discount_weights(self.config.horizon, self.config.discount, rollout.feat.device)
        predicted = self.critic(rollout.feat[:, :-1].detach()).squeeze(-1).float()
        return (weight * 0.5 * (predicted - rollout.returns.detach()).square()).mean(), predicted

    def _imagine(self, world_model: WorldModel,
                 start: dict[str, State], skill: Tensor | None
                 ) -> tuple[Imagined, Tensor, list[TanhNormal | TruncNormal]]:
        log_probs: list[Tensor] = []
        policies: list[TanhNormal | TruncNormal] = []

        def policy(feat: Tensor) -> Tensor:
            distribution = self.actor(with_skill(feat, skill))
            action, log_prob = distribution.rsample()
            log_probs.append(log_prob)
            policies.append(distribution)
            return action

        imagined = world_model.imagine(start, self.config.horizon, policy, self.both)
        return imagined, torch.stack(log_probs, 1), policies

    def act(self, feat: Tensor, sample: bool) -> Tensor:
        """An action ``[N, A]`` for features ``[N, F]``: a sample, or the mean (``tanh(μ)``)."""
        distribution = self.actor(feat)
        return distribution.rsample()[0] if sample else distribution.mode()


@torch.no_grad()
def policy_metrics(policies: list[TanhNormal | TruncNormal]) -> dict[str, Tensor]:
    """What the actor's distributions along imagined trajectories (one per step, ``[N, A]``
    each) say about its behaviour, averaged over starts, steps and action dimensions:

    * ``actor/mean_abs``: ``|μ|`` of the Normal (before the squash for ``tanh_normal``, whose
      ``μ`` lies in [-5, 5]; in [-1, 1] for ``trunc_normal``);
    * ``actor/std``: the Normal's ``σ``;
    * ``actor/saturated``: the probability that an action component lies beyond
      :data:`SATURATED` in magnitude (what ``<phase>/action/saturated`` counts in the
      collected actions, here exact and in imagination);
    * ``actor/action_entropy``: :func:`~seex.nets.distributions.action_entropy`, nats per
      action dimension (``ln 20`` ≈ 3.00 for uniform random actions), comparable across both
      distributions.
    """
    mean, std = (torch.stack([getattr(p, name) for p in policies], 1) for name in ("mean", "std"))
    joined = type(policies[0])(mean, std)
    return {"actor/mean_abs": joined.mean.abs().mean(), "actor/std": joined.std.mean(),
            "actor/saturated": saturated_share(joined, SATURATED).mean(),
            "actor/action_entropy": action_entropy(joined).mean()}


def with_skill(feat: Tensor, skill: Tensor | None) -> Tensor:
    """``feat [N, ..., F] ⊕ skill [N, Z]`` (broadcast over the middle dims), or ``feat``."""
    if skill is None:
        return feat
    skill = skill.reshape(skill.shape[0], *([1] * (feat.dim() - 2)), skill.shape[-1])
    return torch.cat([feat, skill.to(feat.dtype).expand(*feat.shape[:-1], -1)], -1)
