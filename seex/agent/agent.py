"""The agent: world model + behaviour + intrinsic reward, composed (one class for all methods).

``name`` picks the parts: ``seex`` = separated world model + disagreement on ``s⁺``;
``plan2explore`` = one-branch world model + disagreement on the full latent; ``dreamer`` =
one-branch world model and no intrinsic reward. Baselines and outside plug-ins register in
:mod:`seex.intrinsic.registry`.

Rewards. ``update(batch, reward="intrinsic")`` trains the world model without its reward head
(the batch's reward is never read), trains the intrinsic heads on replay, and trains the
actor-critic on the intrinsic reward of imagined transitions. ``reward="extrinsic"`` trains the
reward head on ``batch["reward"]`` (its gradients reach the world model) and the actor-critic
on the predicted reward. ``dreamer`` with ``reward="intrinsic"`` has nothing to optimise in
imagination: only its world model is trained and the actor stays as it is; it is meant to be
pre-trained on random actions (or with ``reward="extrinsic"``) and fine-tuned.

Precision. ``auto`` (the default) is bf16 where the device computes it natively, else fp32
(:func:`seex.machine.resolve_precision`; the agent keeps the resolved value in
:attr:`Agent.precision`). ``bf16`` runs the forward passes under ``torch.autocast`` (CPU or GPU;
losses and distributions in fp32); ``fp16`` (CUDA only) adds a gradient scaler; ``fp32``
disables autocast. ``bf16`` asked for on a CPU that only emulates it runs, with one warning.
"""

from __future__ import annotations

import contextlib
import functools
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from seex.agent.config import AgentConfig, check_one_branch
from seex.behavior.actor_critic import ActorCritic, with_skill
from seex.behavior.returns import StreamNorm
from seex.errors import SeexError
from seex.intrinsic import registry
from seex.intrinsic.skills import Skills
from seex.machine import resolve_precision, slow_precision_warning
from seex.memory import retain_freed_memory
from seex.nets.optim import Optimizer
from seex.rssm import RSSM
from seex.types import WorldModelOutput, check_shape
from seex.world_model.base import WorldModel
from seex.world_model.data import Batch, from_image, prepare_batch, to_image
from seex.world_model.dreamer import DreamerWorldModel
from seex.world_model.separated import SeparatedWorldModel

REWARDS = ("intrinsic", "extrinsic")


def make_agent(config: AgentConfig, action_dim: int, device: str | torch.device = "cpu"):
    """Build the agent described by ``config`` for ``action_dim``-dimensional actions (on a
    CPU, first :func:`seex.memory.retain_freed_memory`)."""
    registry.check_method(config.name)
    if action_dim <= 0:
        raise SeexError(f"action_dim must be positive, got {action_dim}")
    device = torch.device(device)
    if device.type == "cpu":
        retain_freed_memory()  # no fresh zeroed pages for each update's activations
    return Agent(config, action_dim, device)


def build_world_model(config: AgentConfig, action_size: int) -> WorldModel:
    """The separated world model for SeeX-like agents, the one-branch model otherwise."""
    if registry.separated(config.name):
        return SeparatedWorldModel(config.world_model, action_size, config.exo_rec_alpha(),
                                   config.channels_last)
    return DreamerWorldModel(config.world_model, action_size, config.channels_last)


class Agent(nn.Module):
    """World model + actor-critic + optional intrinsic reward (see the module docstring).

    Args:
        config: the resolved agent config.
        action_size: ``A``.
        device: where it lives and computes.
    """

    def __init__(self, config: AgentConfig, action_size: int, device: torch.device):
        super().__init__()
        self.config, self.action_size, self.device = config, action_size, device
        #: the precision it computes in (``auto`` resolved for ``device``) and why
        self.precision, self.precision_reason = resolve_precision(config.precision, device)
        warning = slow_precision_warning(self.precision, device)
        if warning:
            warnings.warn(warning, stacklevel=3)
        scaler = torch.amp.GradScaler("cuda") if self.precision == "fp16" else None
        self.both = config.policy_input == "both"
        self.world_model = build_world_model(config, action_size)
        if self.both and not isinstance(self.world_model, SeparatedWorldModel):
            raise SeexError(f"policy_input=both needs the separated world model; agent "
                            f"{config.name!r} uses the one-branch one")
        if not isinstance(self.world_model, SeparatedWorldModel):  # plug-ins as built-ins
            check_one_branch(config.name, config.world_model)
        intrinsic = registry.plugin_class(config.name)
        kind = getattr(intrinsic, "skill_kind", None)  # DIAYN, APS: skill-conditioned
        self.skills = (Skills(kind, config.intrinsic.skills, config.intrinsic.skill_every)
                       if kind else None)
        self.behavior = ActorCritic(config.behavior, config.optim,
                                    self.world_model.policy_feat_size(self.both)
                                    + (self.skills.size if self.skills else 0), action_size,
                                    self.both, scaler)
        self.intrinsic = (intrinsic(config, self.world_model, action_size, scaler)
                          if intrinsic is not None else None)
        if hasattr(self.intrinsic, "successor"):  # APS's φ must reach fine-tuning: an alias
            self.behavior.actor.add_module("successor", self.intrinsic.successor)  # (not
            # optimised by the actor: its optimiser was built above)
        self._random_skill: tuple[Tensor, Tensor] | None = None
        optim = config.optim
        self.world_model_optimizer = Optimizer.from_config(
            "wm", self.world_model.parameters(), optim, optim.world_model_lr, scaler)
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))
        self.to(device)

    # ------------------------------------------------------------------------- training
    def autocast(self) -> contextlib.AbstractContextManager:
        """The mixed-precision context of this agent's (resolved) precision."""
        if self.precision == "fp32":
            return contextlib.nullcontext()
        dtype = torch.bfloat16 if self.precision == "bf16" else torch.float16
        return torch.autocast(self.device.type, dtype=dtype)

    def prepare(self, batch: dict[str, Tensor]) -> Batch:
        """Check and move a replay batch (``docs/interfaces.md``) to the device."""
        return prepare_batch(batch, self.action_size, self.device,
                             self.config.world_model.image_size)

    def prewarm(self, sample: Callable[[], dict[str, Tensor]]) -> dict[str, float]:
        """What the world model trains on the seed frames before the first update
        (:meth:`WorldModel.prewarm`, e.g. ``world_model.contingency_prewarm``), on the replay
        batches ``sample()`` draws (CPU tensors, as :meth:`update` takes); its metrics
        (``{}`` when nothing is pre-warmed, or this agent has been updated before: a
        snapshot fine-tuned in a new run). The run calls it before its first update."""
        if int(self.updates) > 0:
            return {}
        with self.autocast():
            return self.world_model.prewarm(lambda: self.prepare(sample()))

    def update(self, batch: dict[str, Tensor], reward: str = "intrinsic",
               world_model_only: bool = False) -> dict[str, float]:
        """One update of every part on a replay batch; returns float metrics.

        Args:
            batch: ``image uint8 [B, T, S, S, 3]`` (``S = world_model.image_size``),
                ``action [B, T, A]``, ``reward [B, T]``, ``is_first [B, T]`` (CPU tensors).
            reward: ``"intrinsic"`` (pre-training) or ``"extrinsic"`` (fine-tuning).
            world_model_only: update only the world model (e.g. on a fixed data set).

        Returns:
            metrics such as ``wm/recon``, ``wm/endo/kl``, ``intrinsic/loss``, ``actor/loss``.
        """
        if reward not in REWARDS:
            raise SeexError(f"reward={reward!r} is not valid; choose one of {list(REWARDS)}")
        data = self.prepare(batch)
        skill = self.replay_skill(batch, data)
        metrics, output = self.train_world_model(data, use_reward=reward == "extrinsic")
        if not world_model_only:
            if reward == "extrinsic" and self.skills is not None and not bool(self.skills.chosen):
                self.skills.choose(self.intrinsic.choose_skill(data, output, skill))
            if reward == "intrinsic" and self.intrinsic is not None:
                metrics |= self.train_intrinsic(data, output, skill)
            metrics |= self.train_behavior(output, reward, skill)
            if reward == "intrinsic":
                metrics |= self.reward_norm()
        self.updates += 1
        return to_floats(metrics)

    def train_world_model(self, data: Batch,
                          use_reward: bool) -> tuple[dict[str, Tensor], WorldModelOutput]:
        """One world-model step; returns its metrics (tensors) and the output."""
        with self.autocast():
            output = self.world_model.loss(data, use_reward, int(self.updates))
        metrics = self.world_model_optimizer.step(output.total)
        return metrics | {k: v.detach() for k, v in output.losses.items()} | output.metrics, output

    def replay_skill(self, batch: dict[str, Tensor], data: Batch) -> Tensor | None:
        """``batch["skill"]`` ``[B, T, Z]`` on the device for skill agents (zeros, i.e. "no
        skill", if the batch has none); ``None`` for the other methods."""
        if self.skills is None:
            return None
        shape = (*data.shape, self.skills.size)
        if "skill" not in batch:
            return torch.zeros(shape, device=self.device)
        check_shape("batch['skill']", batch["skill"], shape)
        return torch.as_tensor(batch["skill"]).to(self.device).float()

    def train_intrinsic(self, data: Batch, output: WorldModelOutput,
                        skill: Tensor | None = None) -> dict[str, Tensor]:
        """One step of the intrinsic-reward module on replay (stop-gradient inputs)."""
        with self.autocast():
            if skill is not None:
                return self.intrinsic.update(data, output, skill)
            return self.intrinsic.update(data, output)

    def train_behavior(self, output: WorldModelOutput, reward: str,
                       skill: Tensor | None = None) -> dict[str, Tensor]:
        """One actor-critic step in imagination from every posterior state of the batch
        (skill agents: each start keeps its replay skill, or the chosen one)."""
        if reward == "intrinsic" and self.intrinsic is None:
            return {}
        branches = ("endo", "exo") if self.both else ("endo",)
        start = {name: output.observed[name].post.detach().flatten() for name in branches}
        starts = None
        if self.skills is not None:
            shape = output.observed["endo"].post.batch_shape
            starts = self.skills.starts(skill, shape, self.device)
        label, frozen, first = self.behavior_reward(reward, starts)
        with self.autocast():
            return self.behavior.update(self.world_model, start, label, frozen, skill=starts,
                                        start_reward=first)

    def behavior_reward(self, reward: str, skill: Tensor | None = None) -> tuple:
        """What behaviour learning labels imagined trajectories with: ``(transition reward
        [N, H], modules to freeze, start-state reward [N] or None)`` as functions of the
        :class:`~seex.types.Imagined`. ``"intrinsic"``: the plug-in's reward and 0 for the
        start states (URLB-pixels' Plan2Explore); ``"extrinsic"``: the reward head's, the
        start states' included (URLB-pixels' Dreamer)."""
        if reward == "intrinsic":
            label = self.intrinsic.reward
            if skill is not None:
                label = functools.partial(self.intrinsic.reward, skill=skill)
            return label, (self.intrinsic,), None
        return self.world_model.imagined_reward, (), self.world_model.start_reward

    def reward_norm(self) -> dict[str, Tensor]:
        """``intrinsic/norm_magnitude``: the running mean of the raw intrinsic reward's
        magnitude that divides it (the plug-in's ``norm``, a :class:`StreamNorm`: disagreement,
        ICM, RND, LBS), after this update's imagination folded its batch in; nothing for
        plug-ins without one (APT and APS scale kNN distances instead, DIAYN not at all)."""
        norm = getattr(self.intrinsic, "norm", None)
        if not isinstance(norm, StreamNorm):
            return {}
        return {"intrinsic/norm_magnitude": norm.magnitude.detach()}

    # ------------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: dict[str, Any], state: Any = None,
            mode: str = "train") -> tuple[np.ndarray, dict[str, Any]]:
        """Filter one observation per environment and choose actions.

        Args:
            obs: ``{"image": uint8 [N, S, S, 3], "is_first": bool [N]}``.
            state: the previous return value's state, or ``None`` at the start.
            mode: ``"train"`` samples the actor; ``"eval"`` takes its mean action.

        Returns:
            ``(action float32 [N, A], state)``.
        """
        if mode not in ("train", "eval"):
            raise SeexError(f"mode={mode!r} is not valid; choose 'train' or 'eval'")
        image = to_image(torch.as_tensor(np.asarray(obs["image"])).to(self.device))
        is_first = torch.as_tensor(np.asarray(obs["is_first"]), device=self.device).bool()
        if state is None:
            state = self.initial_state(image.shape[0])
        keep = (~is_first).float()[:, None]
        action = state["action"] * keep
        latent = {}
        with self.autocast():
            for name in ("endo", "exo") if self.both else ("endo",):
                branch = self.world_model.branch(name)
                prev = RSSM.reset(state[name], is_first)
                prior = branch.rssm.img_step(prev, action if branch.rssm.action_size else None)
                latent[name] = branch.rssm.obs_step(prior, branch.encoder(image))
            feat = torch.cat([latent[name].feat() for name in latent], -1)
            extra = {}
            if self.skills is not None:
                skill, age = self.skills.advance(state["skill"], state["age"], is_first)
                feat = with_skill(feat, skill)
                extra = {"skill": skill, "age": age, "replay": {"skill": skill.cpu().numpy()}}
            action = self.behavior.act(feat, sample=mode == "train").float()
        return action.cpu().numpy().astype(np.float32), {**latent, "action": action, **extra}

    def random_extras(self, size: int) -> dict[str, np.ndarray]:
        """Replay extras of the random seed phase: skill agents store skills resampled every
        ``skill_every`` steps, as when acting; nothing for the other methods."""
        if self.skills is None:
            return {}
        if self._random_skill is None or self._random_skill[0].shape[0] != size:
            self._random_skill = (torch.zeros(size, self.skills.size, device=self.device),
                                  torch.full((size,), self.skills.every, device=self.device))
        first = torch.zeros(size, dtype=torch.bool, device=self.device)
        self._random_skill = self.skills.advance(*self._random_skill, first)
        return {"skill": self._random_skill[0].cpu().numpy()}

    def initial_state(self, size: int) -> dict[str, Any]:
        """The recurrent state before the first observation of ``size`` environments."""
        state: dict[str, Any] = {"endo": self.world_model.endo.rssm.initial(size, self.device),
                                 "action": torch.zeros(size, self.action_size,
                                                       device=self.device)}
        if self.both:
            state["exo"] = self.world_model.branch("exo").rssm.initial(size, self.device)
        if self.skills is not None:  # age = every: a skill is drawn at the first step
            state["skill"] = torch.zeros(size, self.skills.size, device=self.device)
            state["age"] = torch.full((size,), self.skills.every, device=self.device)
        return state

    # ---------------------------------------------------------------------- inspection
    @torch.no_grad()
    def reconstruct(self, batch: dict[str, Tensor]) -> dict[str, np.ndarray]:
        """Decoded strips of the first sequence of a batch, ``uint8 [T, S, S, 3]`` each:
        ``obs``, ``recon`` and, for SeeX, ``endo``, ``exo`` and ``mask``."""
        first = {key: value[:1] for key, value in batch.items()}
        data = self.prepare(first)
        with self.autocast():
            images = self.world_model.reconstruct(data)
        strips = {"obs": from_image(data.image[0])}
        for name, image in images.items():
            image = image.float() - 0.5 if name == "mask" else image
            strips[name] = from_image(image[0])
        return {name: strip.cpu().numpy() for name, strip in strips.items()}

    # --------------------------------------------------------------------- checkpoints
    def optimizers(self) -> dict[str, Optimizer]:
        """Every optimiser by name (``world_model``, ``actor``, ``critic``, ``intrinsic``)."""
        found = {"world_model": self.world_model_optimizer, **self.behavior.optimizers()}
        if self.intrinsic is not None:
            found |= self.intrinsic.optimizers()
        return found

    def state_dict(self, *args, **kwargs) -> dict[str, Any]:
        """Module tensors by prefix (``world_model.endo.encoder...``) and ``optim.<name>``."""
        state = super().state_dict(*args, **kwargs)
        if args or kwargs.get("prefix"):
            return state  # called by a parent module: plain module semantics
        for name, optimizer in self.optimizers().items():
            state[f"optim.{name}"] = optimizer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any], strict: bool = True, **kwargs):
        """Load :meth:`state_dict` output; ``optim.*`` entries restore the optimisers."""
        modules = {k: v for k, v in state.items() if not k.startswith("optim.")}
        result = super().load_state_dict(modules, strict=strict, **kwargs)
        for name, optimizer in self.optimizers().items():
            if f"optim.{name}" in state:
                optimizer.load_state_dict(state[f"optim.{name}"])
            elif strict:
                raise KeyError(f"state dict has no optim.{name}")
        return result


def to_floats(metrics: dict[str, Tensor]) -> dict[str, float]:
    """Detached scalar tensors → floats with a single device synchronisation."""
    if not metrics:
        return {}
    values = torch.stack([value.detach().float().reshape(()) for value in metrics.values()])
    return dict(zip(metrics, values.cpu().tolist(), strict=True))

