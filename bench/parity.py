"""Numeric parity of seex with URLB-pixels (mazpie/mastering-urlb), the reference its
Plan2Explore and Dreamer follow: the same weights, batch and noise in both, fp32, one row per
quantity with its relative error (a benchmark script, not a test: it needs a checkout of the
reference; ``tests/test_parity.py`` checks seex against the figures ``--record`` writes).

    python bench/parity.py --reference ../mastering-urlb                  # small and paper
    python bench/parity.py --reference ../mastering-urlb --sizes small    # seconds
    python bench/parity.py --reference ../mastering-urlb --record         # the test's figures

What it does (``docs/parity.md`` has the table and the reasons):

1. :func:`prepare_reference` copies the checkout into a scratch folder and makes the
   reference run on a CPU with today's NumPy (``np.bool``/``np.int`` are gone) and without its
   SLURM launcher (:data:`COMPAT_EDITS`); nothing of it enters seex. :func:`reference_agent`
   imports it and builds its ``Plan2Explore`` or ``DreamerAgent`` at a seex config's sizes
   (other benchmarks can time it: ``agent.update(reference_batch(batch), 0)``).
2. seex's agents are built from a fixed seed; :func:`reference_state` maps their parameters
   onto the reference's modules (its names and layouts: features ``stoch ⊕ deter`` instead of
   ``deter ⊕ stoch``, ``nn.Linear`` instead of batched ensemble weights, the actor's mean and
   std as two layers); loading checks every shape and that nothing is left out.
3. :func:`same_noise` patches the reference's sampling in this process only: its one-hot
   latents are drawn by seex's sampler from the same uniform draws seex makes (the reference's
   ``torch.multinomial`` cannot be fed noise; the distribution and the straight-through
   gradient are the same), and its one-member RSSM ensemble no longer draws a member index
   (a ``torch.randint`` that would shift every later draw). The action noise is already the
   same stream (``torch.randn`` in both). With the same seed before each phase, both draw the
   same numbers in the same order.
4. Both compute, on the same batch and from the same start states: the world model's loss
   terms (image, reward, KL with balancing and free nats, and its gradients without the free
   nats so that the balance is exercised), the disagreement heads' loss, the imagined
   trajectories, Plan2Explore's intrinsic reward, the λ-returns, the actor's and the critic's
   losses and gradients for the intrinsic reward and for the reward head, and every
   optimiser's step.

Deliberate differences (:data:`DELIBERATE`, named in the seex modules' docstrings) are
reported but do not fail the run: the reference's decoder ends with an ELU (seex's does not;
the harness compares the image terms with that ELU removed from the reference, and reports
the loss with it); Plan2Explore's reward normaliser also averages the start state's zero
reward (the harness compares the trajectories with the normaliser off in both and reports the
magnitude); its critic's targets hold the entropy bonus, added in place (the harness
compares the critic with the returns before the bonus, and reports the loss with it). Loss
constants (``½ log 2π`` per Normal dimension, which seex leaves out) are subtracted from the
reference's image and reward losses and added to seex's critic loss (a small squared error
minus the constant would lose the digits compared). Exits 1 when any other row exceeds
``--tolerance``.

Writes ``bench/results/parity.json`` (``--out``): the rows per size and the machine.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import importlib
import io
import json
import math
import shutil
import subprocess
import sys
import tempfile
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from timing import machine
from torch import Tensor, nn

from seex.agent import AgentConfig, load_agent_config, make_agent
from seex.behavior import StreamNorm, discount_weights
from seex.nets.distributions import sample_one_hot
from seex.nets.optim import frozen

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "tests" / "parity_reference.json"
ACTIONS = 6  # walker's action size
TOLERANCE = 1e-4
HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)

#: Edits that make the reference import and run on today's NumPy and without SLURM, in the
#: scratch copy: ``{file: [(old, new), ...]}``; each ``old`` must occur in the file.
COMPAT_EDITS: dict[str, list[tuple[str, str]]] = {
    "dreamer_replay.py": [("np.bool)", "bool)")],
    "envs.py": [("np.int(", "int("), ("dtype=np.bool)", "dtype=bool)")],
    "dreamer_pretrain.yaml": [("  - override hydra/launcher: submitit_local\n", "")],
    "dreamer_finetune.yaml": [("  - override hydra/launcher: submitit_local\n", "")],
}

#: The sizes compared: ``(preset, overrides)``. ``small`` is the ``debug`` preset with the
#: heads' width equal to the embedding's (the reference's heads are as wide as the embedding),
#: two hidden layers in the MLPs and a horizon of 5.
SIZES: dict[str, tuple[str, list[str]]] = {
    "small": ("debug", ["intrinsic.units=128", "behavior.horizon=5", "batch_size=3",
                        "world_model.reward_layers=2", "behavior.actor_layers=2",
                        "behavior.critic_layers=2"]),
    "paper": ("paper", []),
}
#: Every size: fp32, the reference's actor, and Plan2Explore's reward normaliser off (its
#: magnitude is compared on its own, see :data:`DELIBERATE`).
COMMON = ["precision=fp32", "behavior.actor_dist=trunc_normal", "intrinsic.normalize=false",
          "behavior.critic_init=random"]

#: Rows that differ on purpose: ``{row: (seex's quantity, the reason)}`` (the reasons are also
#: in the seex modules' docstrings).
DELIBERATE = {
    "wm/image (reference's final ELU)": (
        "wm/image",
        "the reference's decoder applies an ELU after its last layer (a quirk: its image mean "
        "cannot go below -1 and is bent below 0); seex's ends with the transposed conv "
        "(seex/nets/conv.py). Every other image row is compared with that ELU removed."),
    "dreamer/critic loss (reference's entropy in its targets)": (
        "dreamer/critic loss",
        "the reference's actor_loss adds the entropy bonus to its λ-returns in place "
        "(objective = target[1:]; objective += ent_scale * ent), so its critic then learns "
        "R_h + η H(π(s_{h-1})) for h ≥ 1; seex's critic learns the λ-returns "
        "(seex/behavior/actor_critic.py). No effect at η = 0 (Plan2Explore, SeeX and the other "
        "explorers but DIAYN); the other critic rows use the returns before the bonus."),
    "p2e/reward magnitude": (
        "p2e/reward magnitude",
        "the reference normalises the rewards of the H + 1 imagined states, the start state's "
        "zero included, so its running magnitude averages H/(H + 1) of seex's, which averages "
        "the H transitions' (seex/intrinsic/disagreement.py): a constant factor, (H + 1)/H "
        "once warmed up, on Plan2Explore's reward."),
}


@dataclass(frozen=True)
class Seeds:
    """The seeds of the weights, the batch and each phase's noise."""

    weights: int = 0
    batch: int = 1
    observe: int = 2
    imagine: int = 3


# ----------------------------------------------------------------------------- the reference
def prepare_reference(source: Path, scratch: Path | None = None) -> Path:
    """Copy the checkout ``source`` into ``scratch`` (default: a new temporary folder) and
    apply :data:`COMPAT_EDITS` there; returns the scratch folder."""
    source = Path(source)
    if not (source / "agent" / "dreamer.py").is_file():
        raise SystemExit(f"{source} is not a checkout of mazpie/mastering-urlb")
    scratch = Path(scratch or tempfile.mkdtemp(prefix="mastering-urlb-"))
    shutil.copytree(source, scratch, dirs_exist_ok=True, ignore=shutil.ignore_patterns(".git"))
    for name, edits in COMPAT_EDITS.items():
        path = scratch / name
        text = path.read_text()
        for old, new in edits:
            if old not in text and new not in text:
                raise SystemExit(f"{name}: {old!r} not found (another version of the reference?)")
            text = text.replace(old, new)
        path.write_text(text)
    return scratch


def reference_commit(source: Path) -> str:
    """The checkout's commit, or ``"unknown"`` (an archive without its git metadata)."""
    try:
        return subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def import_reference(scratch: Path) -> types.SimpleNamespace:
    """The reference's modules ``common`` (``agent/dreamer_utils.py``), ``dreamer`` and
    ``plan2explore``, imported from ``scratch`` (first on ``sys.path``)."""
    if str(scratch) not in sys.path:
        sys.path.insert(0, str(scratch))
    with contextlib.redirect_stdout(io.StringIO()):
        return types.SimpleNamespace(
            common=importlib.import_module("agent.dreamer_utils"),
            dreamer=importlib.import_module("agent.dreamer"),
            plan2explore=importlib.import_module("agent.plan2explore"), scratch=scratch)


def reference_config(scratch: Path, config: AgentConfig, method: str) -> tuple[Any, dict]:
    """The reference's config (``configs/dreamer.yaml``, the encoder and decoder of
    ``configs/dmc_pixels.yaml``) at ``config``'s sizes, horizon and batch, on the CPU in fp32,
    and its agent's own settings (``agent/<method>.yaml``: ``reward_norm``, ``actor_ent``,
    ``grad_heads``). The other hyper-parameters stay the reference's: :func:`config_rows`
    compares them with seex's."""
    cfg = OmegaConf.load(scratch / "configs" / "dreamer.yaml")
    pixels = OmegaConf.load(scratch / "configs" / "dmc_pixels.yaml")
    cfg = OmegaConf.merge(cfg, {"encoder": pixels.encoder, "decoder": pixels.decoder})
    wm, behavior = config.world_model, config.behavior
    if wm.encoder_depth != wm.decoder_depth:
        raise SystemExit("the reference has one cnn depth for its encoder and decoder")
    cfg = OmegaConf.merge(cfg, {
        "device": "cpu", "precision": 32, "batch_size": config.batch_size,
        "batch_length": config.batch_length, "imag_horizon": behavior.horizon,
        "rssm": {"deter": wm.deter, "hidden": wm.hidden, "stoch": wm.stoch,
                 "discrete": wm.classes},
        "encoder": {"cnn_depth": wm.encoder_depth}, "decoder": {"cnn_depth": wm.decoder_depth},
        "reward_head": {"layers": wm.reward_layers, "units": wm.reward_units},
        "actor": {"layers": behavior.actor_layers, "units": behavior.actor_units},
        "critic": {"layers": behavior.critic_layers, "units": behavior.critic_units}})
    own = OmegaConf.to_container(OmegaConf.load(scratch / "agent" / f"{method}.yaml"))
    settings = {key: own[key] for key in ("reward_norm", "actor_ent")}
    # seex's world model learns the reward with its gradients whenever it learns one (the
    # reference's fine-tuning setting; its pre-training trains the reward head on stopped
    # features, which changes no loss value)
    settings["grad_heads"] = ["decoder", "reward"]
    return cfg, settings


def build_reference(modules: types.SimpleNamespace, cfg: Any, settings: dict, method: str,
                    action_size: int = ACTIONS) -> nn.Module:
    """The reference's ``Plan2Explore`` (``method="plan2explore"``) or ``DreamerAgent``."""
    cls = (modules.plan2explore.Plan2Explore if method == "plan2explore"
           else modules.dreamer.DreamerAgent)
    obs_space = {"observation": types.SimpleNamespace(shape=(3, 64, 64))}
    with contextlib.redirect_stdout(io.StringIO()):
        return cls(name=method, cfg=copy.deepcopy(cfg), obs_space=obs_space,
                   act_spec=types.SimpleNamespace(shape=(action_size,)), **settings)


def reference_agent(source: Path, config: AgentConfig, method: str = "plan2explore",
                    scratch: Path | None = None, action_size: int = ACTIONS):
    """Prepare the checkout ``source`` (:func:`prepare_reference`) and build the reference's
    agent at ``config``'s sizes; returns ``(agent, modules)``. Its own update is
    ``agent.update(reference_batch(batch), step)``."""
    modules = import_reference(prepare_reference(source, scratch))
    cfg, settings = reference_config(modules.scratch, config, method)
    return build_reference(modules, cfg, settings, method, action_size), modules


def same_noise(modules: types.SimpleNamespace) -> None:
    """Patch the reference's sampling in this process so that it draws seex's noise (see the
    module docstring): one-hot latents from seex's sampler, no ensemble-member draw when the
    ensemble has one member."""
    common = modules.common

    def sample(self, sample_shape=(), seed=None):
        assert tuple(sample_shape) == () and seed is None, (sample_shape, seed)
        return sample_one_hot(self.logits)

    class OneMemberTorch(types.ModuleType):
        """``torch`` for the reference's module, but ``randint(0, 1, ())`` draws nothing."""

        def __getattr__(self, name):
            return getattr(torch, name)

        @staticmethod
        def randint(low, high, size, **kwargs):
            if high - low == 1:
                return torch.full(size, low, dtype=torch.long)
            return torch.randint(low, high, size, **kwargs)

    common.OneHotDist.sample = sample
    common.torch = OneMemberTorch("torch")


def reference_batch(batch: dict[str, Tensor]) -> dict[str, Tensor]:
    """A seex replay batch in the reference's keys and layouts (channels-first images,
    ``reward [B, T, 1]``, ``is_terminal``)."""
    return {"observation": batch["image"].permute(0, 1, 4, 2, 3).contiguous(),
            "action": batch["action"].clone(), "reward": batch["reward"][..., None].clone(),
            "is_first": batch["is_first"].clone(),
            "is_terminal": torch.zeros_like(batch["is_first"])}


# ------------------------------------------------------------------------- the weights' map
def to_seex_feat(feat: Tensor, deter: int) -> Tensor:
    """Reference features ``stoch ⊕ deter`` ``[..., F]`` → seex's ``deter ⊕ stoch``."""
    return torch.cat([feat[..., -deter:], feat[..., :-deter]], -1)


def to_reference_feat(feat: Tensor, deter: int) -> Tensor:
    """seex features ``deter ⊕ stoch`` ``[..., F]`` → the reference's ``stoch ⊕ deter``."""
    return torch.cat([feat[..., deter:], feat[..., :deter]], -1)


def feature_columns(deter: int, feat: int, extra: int = 0) -> Tensor:
    """Column ``j`` of a reference layer reading ``stoch ⊕ deter (⊕ extra)`` is column
    ``columns[j]`` of the seex layer reading ``deter ⊕ stoch (⊕ extra)``."""
    return torch.cat([torch.arange(deter, feat), torch.arange(deter),
                      torch.arange(feat, feat + extra)])


def reference_state(agent, grad: bool = False) -> dict[str, Tensor]:
    """seex ``agent``'s parameters (``grad``: their gradients) in the names and layouts of the
    reference's ``Plan2Explore``/``DreamerAgent`` ``state_dict`` (see the module docstring).
    With ``grad``, parameters without a gradient are left out."""
    wm, behavior = agent.world_model, agent.behavior
    rssm, decoder = wm.endo.rssm, wm.endo.decoder
    columns = feature_columns(rssm.deter, rssm.feat_size)
    out: dict[str, Tensor] = {}

    def read(tensor: Tensor) -> Tensor | None:
        if grad:
            return None if tensor.grad is None else tensor.grad.detach().clone()
        return tensor.detach().clone()

    def put(name: str, value: Tensor | None) -> None:
        if value is not None:
            out[name] = value

    def layer(name: str, module: nn.Module, cols: Tensor | None = None) -> None:
        weight = read(module.weight)
        put(f"{name}.weight", weight[:, cols] if weight is not None and cols is not None
            else weight)
        if module.bias is not None:
            put(f"{name}.bias", read(module.bias))
        elif not grad:  # a layer without bias: the reference's has one, set to zero
            put(f"{name}.bias", torch.zeros(module.weight.shape[0]))

    def mlp(name: str, net: nn.Sequential, split: int | None = None) -> None:
        linears = [m for m in net if isinstance(m, nn.Linear)]
        for i, linear in enumerate(linears[:-1]):
            layer(f"{name}.dense{i}", linear, columns if i == 0 else None)
        last, first = linears[-1], len(linears) == 1
        if split is None:
            return layer(f"{name}._out._out", last, columns if first else None)
        weight, bias = read(last.weight), read(last.bias)
        for part, rows in (("_out", slice(0, split)), ("_std", slice(split, None))):
            put(f"{name}._out.{part}.weight", None if weight is None else weight[rows])
            put(f"{name}._out.{part}.bias", None if bias is None else bias[rows])

    convs = [m for m in wm.endo.encoder.net if isinstance(m, nn.Conv2d)]
    for i, conv in enumerate(convs):
        layer(f"wm.encoder._conv_model.{3 * i}", conv)
    layer("wm.rssm._img_in.0", rssm.transition_in[0])
    layer("wm.rssm._cell._layer", rssm.gru.linear)
    layer("wm.rssm._cell._norm", rssm.gru.norm)
    layer("wm.rssm._ensemble_img_out.0.0", rssm.prior_head[0])
    layer("wm.rssm._ensemble_img_dist.0", rssm.prior_head[2])
    layer("wm.rssm._obs_out.0", rssm.post_head[0])
    layer("wm.rssm._obs_dist", rssm.post_head[2])
    layer("wm.heads.decoder._conv_in.0", decoder.linear, columns)
    transposed = [m for m in decoder.net if isinstance(m, nn.ConvTranspose2d)]
    for i, conv in enumerate(transposed):
        layer(f"wm.heads.decoder._conv_model.{3 * i}", conv)
    mlp("wm.heads.reward", wm.reward.net)
    mlp("_task_behavior.actor", behavior.actor.net.net, split=agent.action_size)
    mlp("_task_behavior.critic", behavior.critic.net)
    mlp("_task_behavior._target_critic", behavior.critic_target.net)
    if agent.intrinsic is not None:
        heads = agent.intrinsic.heads.layers
        if len(heads) != 2:
            raise SystemExit("the reference's disagreement heads have one hidden layer")
        cols = feature_columns(rssm.deter, rssm.feat_size, agent.action_size)
        for k in range(agent.intrinsic.heads.heads):
            for index, ensemble_layer, layer_cols in ((0, heads[0], cols), (2, heads[1], None)):
                weight, bias = read(ensemble_layer.weight), read(ensemble_layer.bias)
                if weight is not None:
                    weight = weight[k].T
                    out[f"disagreement.ensemble.{k}.{index}.weight"] = (
                        weight[:, layer_cols] if layer_cols is not None else weight)
                if bias is not None:
                    out[f"disagreement.ensemble.{k}.{index}.bias"] = bias[k, 0]
    return out


def load_into_reference(reference: nn.Module, agent) -> None:
    """Copy seex ``agent``'s weights into ``reference`` (every shape checked; every
    reference parameter must be set)."""
    state = reference_state(agent)
    own = reference.state_dict()
    for name, value in state.items():
        if name not in own:
            raise SystemExit(f"{name}: no such parameter in the reference")
        if tuple(own[name].shape) != tuple(value.shape):
            raise SystemExit(f"{name}: the reference's is {tuple(own[name].shape)}, seex's "
                             f"maps to {tuple(value.shape)}")
    missing = sorted(set(own) - set(state))
    if missing:
        raise SystemExit(f"reference parameters without a seex counterpart: {missing}")
    reference.load_state_dict(state)


# ---------------------------------------------------------------------------------- the work
def parity_batch(config: AgentConfig, seed: int, action_size: int = ACTIONS
                 ) -> dict[str, Tensor]:
    """A replay batch ``[B, T]`` from its own generator: random images, rewards and actions
    (zero where ``is_first``), episodes starting at ``t = 0`` and, in the first sequence, again
    at ``t = T // 2``."""
    size, length = config.batch_size, config.batch_length
    generator = torch.Generator().manual_seed(seed)
    is_first = torch.zeros(size, length, dtype=torch.bool)
    is_first[:, 0] = True
    is_first[0, length // 2] = True
    action = torch.rand(size, length, action_size, generator=generator) * 2 - 1
    action[is_first] = 0.0
    return {"image": torch.randint(0, 256, (size, length, 64, 64, 3), dtype=torch.uint8,
                                   generator=generator),
            "action": action, "reward": torch.rand(size, length, generator=generator),
            "is_first": is_first}


METHODS = ("plan2explore", "dreamer")


def seex_agents(configs: dict[str, AgentConfig], seeds: Seeds, action_size: int = ACTIONS):
    """seex's Plan2Explore and Dreamer from the weights' seed (the same world model and
    actor-critic: the intrinsic heads are built last)."""
    agents = []
    for method in METHODS:
        torch.manual_seed(seeds.weights)
        agents.append(make_agent(configs[method], action_size))
    return agents


def seex_quantities(configs: dict[str, AgentConfig], seeds: Seeds = Seeds()) -> dict[str, Any]:
    """Every compared quantity of seex's Plan2Explore and Dreamer (``configs`` by method; the
    same sizes), in seex's layouts; gradients and parameters in the reference's names
    (:func:`reference_state`). :func:`reference_quantities` computes the same of the
    reference."""
    p2e, dreamer = seex_agents(configs, seeds)
    config = configs["plan2explore"]
    batch = parity_batch(config, seeds.batch)
    data = p2e.prepare(batch)
    wm = p2e.world_model
    out: dict[str, Any] = {}
    torch.manual_seed(seeds.observe)
    with torch.no_grad():
        output = wm.loss(data, use_reward=True)
    out |= {"wm/image": output.losses["wm/recon"], "wm/reward": output.losses["wm/reward"],
            "wm/kl": output.losses["wm/endo/kl"],
            "wm/kl value": output.metrics["wm/endo/kl_value"],
            "wm/posterior feat": output.observed["endo"].post.feat(),
            "wm/embed": output.observed["endo"].embed}
    start = {"endo": output.observed["endo"].post.detach().flatten()}
    out |= _seex_behaviour(p2e, "intrinsic", start, seeds, "p2e")
    out |= _seex_behaviour(dreamer, "extrinsic", start, seeds, "dreamer")
    heads, before = p2e.intrinsic, reference_state(p2e)
    loss = heads.loss(data, output)
    out["heads/loss"] = loss.detach()
    heads.optimizer.step(loss)
    out["heads/gradient"] = _select(reference_state(p2e, grad=True), "disagreement.")
    out["heads/step"] = _difference(reference_state(p2e), before, "disagreement.")
    wm.endo.kl_free = 0.0
    torch.manual_seed(seeds.observe)
    unclamped = wm.loss(data, use_reward=True)
    unclamped.total.backward()
    out["wm/kl, no free nats"] = unclamped.losses["wm/endo/kl"].detach()
    out["wm/gradient, no free nats"] = _select(reference_state(p2e, grad=True), "wm.")
    wm.zero_grad(set_to_none=True)
    wm.endo.kl_free = config.world_model.kl_free
    torch.manual_seed(seeds.observe)
    before = reference_state(p2e)
    p2e.world_model_optimizer.step(wm.loss(data, use_reward=True).total)
    out["wm/gradient"] = _select(reference_state(p2e, grad=True), "wm.")
    out["wm/step"] = _difference(reference_state(p2e), before, "wm.")
    return out


def _seex_behaviour(agent, reward: str, start, seeds: Seeds, name: str) -> dict[str, Any]:
    label, frozen_modules, first = agent.behavior_reward(reward)
    behavior, before = agent.behavior, reference_state(agent)
    torch.manual_seed(seeds.imagine)
    with frozen(agent.world_model, *frozen_modules):
        rollout = behavior.rollout(agent.world_model, start, label, start_reward=first)
    out = {f"{name}/imagined feat": rollout.imagined.endo.feat().detach(),
           f"{name}/imagined action": rollout.imagined.action.detach(),
           f"{name}/reward": rollout.reward.detach(),
           f"{name}/start reward": rollout.start_reward.detach(),
           f"{name}/returns": rollout.returns.detach(),
           f"{name}/actor entropy": rollout.entropy[:, :-1].mean().detach()}
    if name == "p2e":
        norm = StreamNorm(agent.config.intrinsic.momentum)
        norm(rollout.reward.detach())
        out[f"{name}/reward magnitude"] = norm.magnitude.clone()
    actor_loss = behavior.actor_loss(rollout)
    behavior.actor_optimizer.step(actor_loss)
    critic_loss, _ = behavior.critic_loss(rollout)
    behavior.critic_optimizer.step(critic_loss)
    state, grads = reference_state(agent), reference_state(agent, grad=True)
    # the reference's critic loss is a Normal's NLL: its ½ log 2π per state counts (a small
    # squared error minus that constant would lose the digits that are compared)
    weight = discount_weights(behavior.config.horizon, behavior.config.discount, "cpu")
    return out | {f"{name}/actor loss": actor_loss.detach(),
                  f"{name}/actor gradient": _select(grads, "_task_behavior.actor."),
                  f"{name}/actor step": _difference(state, before, "_task_behavior.actor."),
                  f"{name}/critic loss": critic_loss.detach() + HALF_LOG_2PI * weight.mean(),
                  f"{name}/critic gradient": _select(grads, "_task_behavior.critic."),
                  f"{name}/critic step": _difference(state, before, "_task_behavior.critic.")}


def _difference(after: dict[str, Tensor], before: dict[str, Tensor],
                prefix: str) -> dict[str, Tensor]:
    """What a step changed: ``after - before`` under ``prefix``."""
    return {k: v - before[k] for k, v in after.items() if k.startswith(prefix)}


def _select(state: dict[str, Tensor], prefix: str) -> dict[str, Tensor]:
    return {k: v for k, v in state.items() if k.startswith(prefix)}


def reference_quantities(modules: types.SimpleNamespace, configs: dict[str, AgentConfig],
                         seex: dict[str, Any], seeds: Seeds = Seeds()) -> dict[str, Any]:
    """The quantities of :func:`seex_quantities`, of the reference built from the same seex
    weights, on the same batch, with the same noise (:func:`same_noise` must be applied).

    Two stages read seex's results ``seex`` rather than the reference's own, so that their rows
    measure that stage alone: the heads read seex's posterior features and embeddings (their
    first layer's gradient sums over every pair with much cancellation: at the paper size a
    difference of 3e-7 in its inputs, the world models' own, moves it by 1e-4), and every
    optimiser steps with seex's gradient (Adam's first step divides each gradient by its size,
    so a gradient near ε would amplify the rounding of the gradient rows). The gradients and
    the inputs are rows of their own."""
    p2e, dreamer = (_reference_from(modules, configs[method], agent, method) for agent, method
                    in zip(seex_agents(configs, seeds), METHODS, strict=True))
    config = configs["plan2explore"]
    batch = reference_batch(parity_batch(config, seeds.batch))
    pixels = 3 * 64 * 64
    decoder = p2e.wm.heads["decoder"]._conv_model
    final_elu, decoder[-1] = decoder[-1], nn.Identity()  # seex's decoder has none
    out: dict[str, Any] = {}
    torch.manual_seed(seeds.observe)
    with torch.no_grad():
        _, _, outputs, metrics = p2e.wm.loss(batch)
    deter = config.world_model.deter
    out |= {"wm/image": metrics["observation_loss"] - HALF_LOG_2PI * pixels,
            "wm/reward": metrics["reward_loss"] - HALF_LOG_2PI,
            "wm/kl": metrics["kl_loss"].reshape(()), "wm/kl value": outputs["kl"].mean(),
            "wm/posterior feat": to_seex_feat(outputs["feat"], deter),
            "wm/embed": outputs["embed"]}
    decoder[-1] = final_elu
    torch.manual_seed(seeds.observe)
    with torch.no_grad():
        _, _, _, quirk = p2e.wm.loss(batch)
    out["wm/image (reference's final ELU)"] = quirk["observation_loss"] - HALF_LOG_2PI * pixels
    decoder[-1] = nn.Identity()
    dreamer.wm.heads["decoder"]._conv_model[-1] = nn.Identity()
    start = {k: v.detach() for k, v in outputs["post"].items()}
    out |= _reference_behaviour(modules, p2e, start, batch, seeds, config, "p2e", seex)
    out |= _reference_behaviour(modules, dreamer, start, batch, seeds, config, "dreamer", seex)
    size, length = config.batch_size, config.batch_length
    pairs = size * (length - 1)
    heads, before = p2e.disagreement, _state(p2e)
    feat = to_reference_feat(seex["wm/posterior feat"], deter)
    with modules.common.RequiresGrad(heads):
        error = heads(feat[:, :-1].reshape(pairs, -1), batch["action"][:, 1:].reshape(pairs, -1),
                      seex["wm/embed"][:, 1:].reshape(pairs, -1))
        # seex leaves out the pairs that cross an episode start; the reference averages all
        valid = ~batch["is_first"][:, 1:].reshape(pairs)
        loss = error[valid].mean()
        out["heads/loss"] = loss.detach()
        grads = _stepped(p2e, p2e.disagreement_opt, loss, heads.parameters(),
                         seex["heads/gradient"])
    out["heads/gradient"] = _select(grads, "disagreement.")
    out["heads/step"] = _change(p2e, before, "disagreement.")
    p2e.cfg.kl.free = 0.0
    torch.manual_seed(seeds.observe)
    with modules.common.RequiresGrad(p2e.wm):
        unclamped, _, _, metrics = p2e.wm.loss(batch)
        unclamped.backward()
    out["wm/kl, no free nats"] = metrics["kl_loss"].reshape(()).detach()
    out["wm/gradient, no free nats"] = _select(_grads(p2e), "wm.")
    p2e.wm.zero_grad(set_to_none=True)
    p2e.cfg.kl.free = config.world_model.kl_free
    torch.manual_seed(seeds.observe)
    before = _state(p2e)
    with modules.common.RequiresGrad(p2e.wm):
        model_loss, _, _, _ = p2e.wm.loss(batch)
        grads = _stepped(p2e, p2e.wm.model_opt, model_loss, p2e.wm.parameters(),
                         seex["wm/gradient"])
    out["wm/gradient"] = _select(grads, "wm.")
    out["wm/step"] = _change(p2e, before, "wm.")
    return out


def _reference_from(modules, config: AgentConfig, agent, method: str) -> nn.Module:
    cfg, settings = reference_config(modules.scratch, config, method)
    settings["reward_norm"] = dict(settings["reward_norm"], momentum=1.0)  # off (DELIBERATE)
    reference = build_reference(modules, cfg, settings, method)
    load_into_reference(reference, agent)
    return reference


def _reference_behaviour(modules, agent, start, batch, seeds: Seeds, config: AgentConfig,
                         name: str, seex: dict[str, Any]) -> dict[str, Any]:
    common, behavior = modules.common, agent._task_behavior
    deter, horizon = config.world_model.deter, config.behavior.horizon
    before = _state(agent)
    with common.RequiresGrad(behavior.actor):
        torch.manual_seed(seeds.imagine)
        seq = agent.wm.imagine(behavior.actor, start, batch["is_terminal"], horizon)
        reward = (agent.compute_intr_reward(seq) if name == "p2e"
                  else agent.wm.heads["reward"](seq["feat"]).mean)
        raw = reward.detach().clone()
        seq["reward"], _ = behavior.rewnorm(reward)
        target, _ = behavior.target(seq)
        returns = target.detach().clone()  # actor_loss adds the entropy bonus to target[1:]
        actor_loss, metrics = behavior.actor_loss(seq, target)
        actor_grads = _stepped(agent, behavior.actor_opt, actor_loss, behavior.actor.parameters(),
                               seex[f"{name}/actor gradient"])
    out = {f"{name}/imagined feat": to_seex_feat(seq["feat"].detach(), deter).transpose(0, 1),
           f"{name}/imagined action": seq["action"][1:].detach().transpose(0, 1),
           f"{name}/reward": raw[1:, :, 0].T, f"{name}/start reward": raw[0, :, 0],
           f"{name}/returns": returns[:, :, 0].T,
           f"{name}/actor entropy": metrics["actor_ent"].detach(),
           f"{name}/actor loss": actor_loss.detach()}
    if name == "p2e":
        own = OmegaConf.load(modules.scratch / "agent" / "plan2explore.yaml").reward_norm
        norm = common.StreamNorm(**own, device="cpu")
        norm(raw.clone())
        out[f"{name}/reward magnitude"] = norm.mag.clone()
    seq = {k: v.detach() for k, v in seq.items()}
    with common.RequiresGrad(behavior.critic):
        if name == "dreamer":  # η > 0: the reference's critic targets hold the bonus
            quirk, _ = behavior.critic_loss(seq, target)
            out[f"{name}/critic loss (reference's entropy in its targets)"] = quirk.detach()
        critic_loss, _ = behavior.critic_loss(seq, returns)
        critic_grads = _stepped(agent, behavior.critic_opt, critic_loss,
                                behavior.critic.parameters(), seex[f"{name}/critic gradient"])
    return out | {f"{name}/actor gradient": _select(actor_grads, "_task_behavior.actor."),
                  f"{name}/actor step": _change(agent, before, "_task_behavior.actor."),
                  f"{name}/critic loss": critic_loss.detach(),
                  f"{name}/critic gradient": _select(critic_grads, "_task_behavior.critic."),
                  f"{name}/critic step": _change(agent, before, "_task_behavior.critic.")}


def _stepped(agent: nn.Module, optimizer, loss: Tensor, parameters,
             given: dict[str, Tensor]) -> dict[str, Tensor]:
    """Run the reference's optimiser on ``loss`` (backward, clip, weight decay, Adam) but let
    Adam step with the ``given`` gradients (seex's, by the reference's names); returns the
    reference's own gradients, after clipping, by the agent's parameter names (the optimiser
    zeroes them afterwards)."""
    names = {id(p): n for n, p in agent.named_parameters()}
    recorded: dict[str, Tensor] = {}
    adam = optimizer._opt
    original = adam.step

    def step(*args, **kwargs):
        for p in parameters_list:
            if p.grad is not None:
                recorded[names[id(p)]] = p.grad.detach().clone()
                p.grad.copy_(given[names[id(p)]])
        return original(*args, **kwargs)

    parameters_list = list(parameters)
    adam.step = step
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            optimizer(loss, parameters_list)
    finally:
        del adam.step
    return recorded


def _change(agent: nn.Module, before: dict[str, Tensor], prefix: str) -> dict[str, Tensor]:
    """What a step changed: the parameters under ``prefix`` minus ``before``."""
    return {n: p.detach() - before[n] for n, p in agent.named_parameters()
            if n.startswith(prefix)}


def _grads(agent: nn.Module) -> dict[str, Tensor]:
    return {n: p.grad.detach().clone() for n, p in agent.named_parameters() if p.grad is not None}


def _state(agent: nn.Module) -> dict[str, Tensor]:
    return {n: p.detach().clone() for n, p in agent.named_parameters()}


# ------------------------------------------------------------------------------- comparison
def relative_error(got: Any, expected: Any) -> float:
    """``‖got - expected‖ / ‖expected‖`` (Frobenius, float64); for dicts of tensors the
    largest over the tensors whose norm is not zero in either."""
    if isinstance(expected, dict):  # a tensor only one side has counts as zeros on the other
        names = sorted(set(got) | set(expected))
        pairs = [(got.get(k, torch.zeros_like(expected.get(k, got.get(k)))),
                  expected.get(k, torch.zeros_like(got.get(k, expected.get(k))))) for k in names]
        errors = [relative_error(a, b) for a, b in pairs
                  if float(a.norm()) > 0 or float(b.norm()) > 0]
        return max(errors, default=0.0)
    got, expected = (torch.as_tensor(x).detach().double() for x in (got, expected))
    if got.shape != expected.shape:
        raise SystemExit(f"shapes differ: {tuple(got.shape)} vs {tuple(expected.shape)}")
    return float((got - expected).norm() / expected.norm().clamp(min=1e-30))


def compare(got: dict[str, Any], expected: dict[str, Any], tolerance: float) -> list[dict]:
    """One row per quantity of ``expected``: relative error and whether it passes."""
    rows = []
    for name, value in expected.items():
        if name in DELIBERATE:
            error = relative_error(got[DELIBERATE[name][0]], value)
            rows.append({"quantity": name, "relative_error": error, "status": "deliberate"})
            continue
        error = relative_error(got[name], value)
        rows.append({"quantity": name, "relative_error": error,
                     "status": "ok" if error <= tolerance else "FAIL"})
    return rows


#: seex's hyper-parameters and the reference's keys for them (``configs/dreamer.yaml``): the
#: optimiser settings are each of its three optimisers' (``model_opt`` stands for them).
SETTINGS = (
    ("kl balance", "world_model.kl_balance", "kl.balance"),
    ("kl free nats", "world_model.kl_free", "kl.free"),
    ("discount", "behavior.discount", "discount"),
    ("return λ", "behavior.return_lambda", "discount_lambda"),
    ("horizon", "behavior.horizon", "imag_horizon"),
    ("actor min std", "behavior.actor_min_std", "actor.min_std"),
    ("target critic period", "behavior.target_every", "slow_target_update"),
    ("actor gradient", "behavior.actor_grad", "actor_grad"),
    ("world model lr", "optim.world_model_lr", "model_opt.lr"),
    ("actor lr", "optim.actor_lr", "actor_opt.lr"),
    ("critic lr", "optim.critic_lr", "critic_opt.lr"),
    ("adam eps", "optim.eps", "model_opt.eps"),
    ("grad clip", "optim.clip", "model_opt.clip"),
    ("weight decay", "optim.weight_decay", "model_opt.wd"),
)
_SHARED_OPTIM = ("eps", "clip", "wd")


def seex_value(config: AgentConfig, path: str) -> Any:
    """``config``'s value at dotted ``path``."""
    value: Any = config
    for part in path.split("."):
        value = getattr(value, part)
    return value


def with_seex_settings(cfg: Any, config: AgentConfig) -> Any:
    """The reference's config with seex's :data:`SETTINGS` (the optimiser settings in all
    three of its optimisers), so that only the implementations differ."""
    cfg = copy.deepcopy(cfg)
    for _, path, key in SETTINGS:
        value = seex_value(config, path)
        OmegaConf.update(cfg, key, value, merge=False)
        name, _, leaf = key.partition(".")
        if name == "model_opt" and leaf in _SHARED_OPTIM:
            for other in ("actor_opt", "critic_opt"):
                OmegaConf.update(cfg, f"{other}.{leaf}", value, merge=False)
    # the reference's configs leave it out (its ActorCritic reads it only under actor_grad=both)
    OmegaConf.update(cfg, "actor_grad_mix", config.behavior.actor_grad_mix, merge=False)
    return cfg


def config_rows(config: AgentConfig, scratch: Path) -> list[dict]:
    """seex's hyper-parameters against the reference's configs (the paper size)."""
    cfg = OmegaConf.load(scratch / "configs" / "dreamer.yaml")
    p2e = OmegaConf.load(scratch / "agent" / "plan2explore.yaml")
    dreamer = OmegaConf.load(scratch / "agent" / "dreamer.yaml")
    optim = config.optim
    pairs = {name: (seex_value(config, path), OmegaConf.select(cfg, key))
             for name, path, key in SETTINGS}
    pairs |= {
        "heads lr": (optim.intrinsic_lr, cfg.model_opt.lr),
        "p2e reward norm momentum": (config.intrinsic.momentum, p2e.reward_norm.momentum),
        "batch": ((config.batch_size, config.batch_length), (cfg.batch_size, cfg.batch_length)),
    }
    rows = [{"quantity": f"config/{k}", "seex": s, "reference": r,
             "status": "ok" if s == r else "FAIL"} for k, (s, r) in pairs.items()]
    seex_dist = load_agent_config("paper", "plan2explore", "walker").behavior.actor_dist
    rows.append({"quantity": "config/actor dist", "seex": seex_dist,
                 "reference": cfg.actor.dist,
                 "status": "ok" if seex_dist == cfg.actor.dist else "FAIL"})
    for method, own in (("plan2explore", p2e), ("dreamer", dreamer)):
        entropy = load_agent_config("paper", method, "walker").behavior.actor_entropy
        rows.append({"quantity": f"config/{method} actor entropy", "seex": entropy,
                     "reference": float(own.actor_ent),
                     "status": "ok" if entropy == float(own.actor_ent) else "FAIL"})
    return rows


# ---------------------------------------------------------------------------- record / test
def fingerprint(value: Any) -> list[float]:
    """A few numbers that change with any entry of ``value`` (a scalar, a tensor or a dict of
    tensors, joined in name order): its sum, absolute sum, norm and four fixed random
    projections."""
    if isinstance(value, dict):
        value = torch.cat([value[k].detach().double().flatten() for k in sorted(value)])
    flat = torch.as_tensor(value).detach().double().flatten()
    generator = torch.Generator().manual_seed(0)
    projections = [float(flat @ torch.randn(flat.numel(), generator=generator,
                                            dtype=torch.float64)) for _ in range(4)]
    return [float(flat.sum()), float(flat.abs().sum()), float(flat.norm()), *projections]


def fingerprint_error(got: list[float], expected: list[float]) -> float:
    """``‖got - expected‖ / ‖expected‖`` of two fingerprints."""
    got_t, expected_t = torch.tensor(got), torch.tensor(expected)
    return float((got_t - expected_t).norm() / expected_t.norm().clamp(min=1e-30))


def size_configs(size: str, *overrides: str) -> dict[str, AgentConfig]:
    """seex's configs of :data:`METHODS` at one of :data:`SIZES` (walker)."""
    preset, own = SIZES[size]
    return {method: load_agent_config(preset, method, "walker", [*COMMON, *own, *overrides])
            for method in METHODS}


# ------------------------------------------------------------------------------------ main
def parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", type=Path, required=True,
                        help="a checkout of mazpie/mastering-urlb (left unchanged)")
    parser.add_argument("--scratch", type=Path, default=None,
                        help="where to put the edited copy (default: a new temporary folder)")
    parser.add_argument("--sizes", nargs="+", default=list(SIZES), choices=list(SIZES))
    parser.add_argument("--batch", type=int, nargs=2, metavar=("B", "T"), default=None,
                        help="batch of the paper size (default: the preset's 50 × 50)")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--tolerance", type=float, default=TOLERANCE)
    parser.add_argument("--record", action="store_true",
                        help=f"write the small size's reference figures to {RECORD.name}")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "parity.json")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Compare every size, print the rows, write the JSON (and the record); 1 on a failure."""
    args = parse(argv)
    torch.set_num_threads(args.threads)
    scratch = prepare_reference(args.reference, args.scratch)
    modules = import_reference(scratch)
    same_noise(modules)
    results, failed = {}, False
    for size in args.sizes:
        batch = ([f"batch_size={args.batch[0]}", f"batch_length={args.batch[1]}"]
                 if size == "paper" and args.batch else [])
        configs = size_configs(size, *batch)
        config = configs["plan2explore"]
        got = seex_quantities(configs)
        expected = reference_quantities(modules, configs, got)
        rows = compare(got, expected, args.tolerance)
        if size == "paper":
            rows += config_rows(load_agent_config("paper", "plan2explore", "walker"), scratch)
        results[size] = {"batch": [config.batch_size, config.batch_length], "rows": rows}
        print(f"\n{size} (batch {config.batch_size} × {config.batch_length})")
        for row in rows:
            shown = (f"{row['relative_error']:.1e}" if "relative_error" in row
                     else f"{row['seex']} | {row['reference']}")
            print(f"  {row['quantity']:<58} {shown:>16}  {row['status']}")
            failed |= row["status"] == "FAIL"
        if args.record and size == "small":
            record(expected, reference_commit(args.reference))
    for name, (_, reason) in DELIBERATE.items():
        print(f"deliberate: {name}: {reason}")
    data = {"machine": machine(), "reference": str(args.reference),
            "reference_commit": reference_commit(args.reference), "tolerance": args.tolerance,
            "results": results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1, default=str) + "\n")
    return 1 if failed else 0


def record(expected: dict[str, Any], commit: str) -> None:
    """Write the reference's small-size figures (:func:`fingerprint`) for the test."""
    figures = {name: fingerprint(value) for name, value in expected.items()
               if name not in DELIBERATE}
    data = {"reference": "mazpie/mastering-urlb", "commit": commit, "size": "small",
            "seeds": dataclasses.asdict(Seeds()),
            "figures": figures}
    RECORD.write_text(json.dumps(data, indent=1) + "\n")
    print(f"recorded {len(figures)} figures in {RECORD}")


if __name__ == "__main__":
    sys.exit(main())
