"""Ensemble disagreement on the next embedding: SeeX (§4.2) and Plan2Explore.

``K`` heads ``q_k(ĥ_{t+1} | s_t, a_t) = N(μ_k(s_t, a_t), σ²)`` are trained on replay to predict
the next encoder embedding ``h_{t+1} = E(o_{t+1})`` from the current latent feature and the
action taken in it, with gradients stopped on both inputs and targets (the world model is not
changed by this training). Each head is one hidden layer with ReLU (``head_activation=elu``:
ELU, seex's heads before they followed the reference), and the heads minimise the L2 norm of
their error ``‖h_{t+1} - μ_k‖₂`` averaged over heads and pairs, as URLB-pixels' Plan2Explore
(``agent/plan2explore.py``, ``Disagreement``); ``intrinsic.head_loss=mse`` sums each head's
mean squared error instead, the fixed-variance Gaussian likelihood that SeeX §4.2
names (the paper says neither which loss nor which activation). The intrinsic reward of an
imagined transition is the variance of the ``K`` predicted means, averaged over the embedding
dims::

    r_t = mean_e Var_k( μ_k(s_t, a_t)[e] )          (sample variance, 1/(K - 1))

optionally divided by a running mean of its magnitude (momentum 0.95, as in the reference).

* SeeX: ``s_t`` is the endogenous feature ``s⁺_t`` and the target is ``h⁺_{t+1} = E⁺(o_{t+1})``.
* Plan2Explore: the same module on the one-branch world model, whose only branch is stored as
  ``endo``: input the full latent ``z_t``, target the embedding ``E(o_{t+1})``.

The target is the paper's (§4.2, ``ĥ⁺_{t+1}``) and URLB-pixels' (``embed``) by default;
``intrinsic.target=endo_stoch`` predicts the posterior's one-hot stochastic state
``s_{t+1}`` (``S × C``) instead, as DreamerV2's Plan2Explore offers (``disag_target: stoch``).

``intrinsic.action_input=false`` leaves the action out of the heads' input: they predict
``h_{t+1}`` from ``s_t`` alone (a variant measured at the CPU study's ``toy_reach`` sizes in
``docs/parity.md``, where it did not change how the explorer covers the positions).

In imagination the heads read the imagined feature with gradients (the actor learns through
the dynamics) and the action with its gradient stopped, as URLB-pixels does
(``stop_gradient(seq['action'])``): the actor must not learn to fool the heads through their
action input.

Action convention of replay batches: ``action[:, t]`` is ``a_{t-1}``, so the action taken in
state ``t`` is ``action[:, t + 1]``; pairs that cross an episode start (``is_first[:, t+1]``)
are left out (the reference trains on them too: the next embedding is then a new episode's).

Imagination's fast path (:func:`frozen_reward`): there the heads are frozen (their weights
get no gradient), the stochastic part of every feature is a one-hot sample in value and the
start states' transitions read the detached start state and a detached action, so no
gradient can flow through them. The reward of the start states is computed without autograd;
for the others one autograd function computes the heads and the disagreement block by block
of rows, the first layer gathering the rows of its weight that the one-hot variables select
instead of multiplying by 1024 mostly-zero columns, and its backward computes the gradient in
the features only (not in the weights, not in the detached action), the ReLUs' masks and the
reward's gradient applied in cache. Same values and gradients as the plain path
(``tests/test_intrinsic.py``); used in fp32 (under autocast the plain path runs).

The reward normaliser averages the magnitude of the ``H`` imagined transitions' rewards; the
reference's also averages the start state's reward of 0 (its rewards are the ``H + 1``
imagined states'), so once warmed up its normalised rewards are ``(H + 1) / H`` times seex's:
a constant factor, kept deliberately (``docs/parity.md``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from seex.behavior.returns import StreamNorm
from seex.errors import SeexError
from seex.intrinsic.config import HEAD_LOSSES
from seex.nets import EnsembleMLP
from seex.nets.optim import Optimizer
from seex.types import Imagined, State, WorldModelOutput, check_shape

if TYPE_CHECKING:
    from seex.intrinsic.config import PluginConfig
    from seex.world_model.base import WorldModel
    from seex.world_model.data import Batch


#: The heads' hidden activation by ``intrinsic.head_activation``.
ACTIVATIONS = {"relu": nn.functional.relu, "elu": nn.functional.elu}

BLOCK_ELEMENTS = 1 << 17
"""Elements of one block of :func:`disagreement`'s forward pass (``K × rows × E`` fp32, 512 KiB):
it stays in a core's cache through the pass's five steps."""


def disagreement(predictions: Tensor, block: int = BLOCK_ELEMENTS) -> Tensor:
    """Variance across heads averaged over dims: ``[K, ..., E]`` → ``[...]`` (fp32).

    ``mean_e Σ_k (μ_k - μ̄)² / (K - 1)``, the sample variance as URLB-pixels' ``torch.var``
    (``K ≥ 2``), with a hand-written gradient, ``2 (μ_k - μ̄) / ((K - 1) E)`` times the
    incoming one (the ``μ̄`` term of the chain rule sums to zero over ``k``). The forward pass
    goes through blocks of about ``block`` elements (all heads, some rows, all dims): each is
    widened to fp32, centred, reduced and written back centred in the predictions' own (often
    bf16) dtype for the backward pass while it is in cache. On a CPU, forward + backward is
    2.5× faster than the same steps on the whole tensor with bf16 predictions at the ``small``
    preset (``bench/disagreement.py``); on a GPU the whole tensor is one block (kernel
    launches per block would cost more). ``torch.var`` gives the same numbers
    (``tests/test_intrinsic.py``).
    """
    if predictions.shape[0] < 2:
        raise ValueError(f"disagreement needs at least 2 heads, got {predictions.shape[0]}")
    return _Disagreement.apply(predictions, block)


def heads_loss(predictions: Tensor, target: Tensor, valid: Tensor, kind: str = "norm") -> Tensor:
    """The heads' loss on the ``valid [...]`` pairs: predictions ``[K, ..., E]`` of ``target
    [..., E]``. ``"norm"``: the mean over heads and pairs of the error's L2 norm (URLB-pixels);
    ``"mse"``: the sum over heads of each head's mean squared error."""
    if kind not in HEAD_LOSSES:
        raise SeexError(f"heads loss {kind!r} is not one of {', '.join(HEAD_LOSSES)}")
    valid = valid.float()
    count = valid.sum().clamp(min=1.0)
    if kind == "norm":
        error = torch.linalg.vector_norm(predictions.float() - target, dim=-1)
        return (error * valid).sum() / (count * error.shape[0])
    error = (predictions.float() - target).square().mean(-1)
    return ((error * valid).flatten(1).sum(1) / count).sum()


def block_rows(device: torch.device, heads: int, dims: int, rows: int, block: int) -> int:
    """Rows per block of :func:`disagreement`: about ``block`` elements of ``heads × dims`` per
    row on a CPU (at least one row); on a GPU all rows (one block: a kernel launch per step of
    each block would cost more than the cache saves)."""
    if device.type != "cpu":
        return max(1, rows)
    return max(1, block // (heads * dims))


class _Disagreement(torch.autograd.Function):
    @staticmethod
    def forward(ctx, predictions: Tensor, block: int) -> Tensor:
        heads, dims = predictions.shape[0], predictions.shape[-1]
        flat = predictions.reshape(heads, -1, dims)
        rows = flat.shape[1]
        step = block_rows(flat.device, heads, dims, rows, block)
        centred = torch.empty(flat.shape, dtype=flat.dtype, device=flat.device)
        norms = torch.empty(heads, rows, dtype=torch.float32, device=flat.device)
        # block buffers, reused: mixed-dtype ops and fresh temporaries are slow on a CPU
        wide = torch.empty(heads, min(step, rows), dims, dtype=torch.float32, device=flat.device)
        mean = torch.empty(wide.shape[1:], dtype=torch.float32, device=flat.device)
        for start in range(0, rows, step):
            part, n = slice(start, start + step), min(step, rows - start)
            x, m = wide[:, :n], mean[:n]
            x.copy_(flat[:, part])
            x.sub_(torch.mean(x, 0, out=m))
            # per head and row over the contiguous dims (a norm over (heads, dims) is slower)
            torch.linalg.vector_norm(x, 2, dim=-1, out=norms[:, part])
            centred[:, part] = x
        reward = norms.square_().sum(0).div_((heads - 1) * dims)
        ctx.save_for_backward(centred)
        ctx.shape = predictions.shape
        return reward.view(predictions.shape[1:-1])

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None]:
        (centred,) = ctx.saved_tensors
        heads, dims = centred.shape[0], centred.shape[-1]
        scale = grad.float().mul(2.0 / ((heads - 1) * dims)).reshape(1, -1, 1).to(centred.dtype)
        return (centred * scale).view(ctx.shape), None


FROZEN_BLOCK_ROWS = 256
"""Rows of one block of :func:`frozen_reward` on a CPU: its hidden activations (``K × rows ×
units``, 7.5 MiB at ``paper``) and the gradients that replace them stay in cache."""


def is_one_hot(stoch: Tensor) -> Tensor:
    """``stoch [..., S, C]`` has one nonzero entry per variable everywhere (a 0-dim bool); its
    value may differ from 1 (a straight-through sample's is ``(1 + p) - p``, 1 up to a
    rounding): :func:`frozen_reward` multiplies by it."""
    return (stoch.count_nonzero(-1) == 1).all()


def frozen_reward(heads: EnsembleMLP, state: State, action: Tensor,
                  block: int = FROZEN_BLOCK_ROWS) -> Tensor:
    """``disagreement(heads(state.feat() ⊕ action))`` ``[...]`` for frozen ReLU heads
    (``[...]`` states with a one-hot ``stoch``, ``action [..., A]`` detached): differentiable
    in ``deter`` and ``stoch`` only (see the module docstring)."""
    lead = state.batch_shape
    deter, stoch = state.deter.reshape(-1, state.deter.shape[-1]), state.stoch.flatten(-2)
    stoch = stoch.reshape(-1, stoch.shape[-1])
    variables = state.stoch.detach().reshape(deter.shape[0], *state.stoch.shape[-2:])
    index = variables.abs().argmax(-1, keepdim=True)
    value = variables.gather(-1, index).squeeze(-1)  # the nonzero of each variable
    index = index.squeeze(-1) + torch.arange(index.shape[1], device=index.device) * (
        state.stoch.shape[-1])
    dense = torch.cat([deter.detach(), action.reshape(deter.shape[0], -1).to(deter.dtype),
                       deter.new_ones(deter.shape[0], 1)], -1)
    rows = block if deter.device.type == "cpu" else max(1, deter.shape[0])
    reward = _FrozenReward.apply(deter, stoch, dense, (index, value), heads, rows)
    return reward.view(lead)


def _first_layer(heads: EnsembleMLP, deter: int, stoch: int) -> tuple[Tensor, Tensor]:
    """The first layer's weight as ``(dense [D + A + 1, K·U], one_hot [S·C, K·U])``: the rows
    read by ``deter ⊕ action ⊕ 1`` (the bias last) and those the one-hot columns select."""
    first = heads.layers[0]
    weight = first.weight.detach().transpose(0, 1).reshape(heads.inputs, -1)
    dense = torch.cat([weight[:deter], weight[deter + stoch:],
                       first.bias.detach().reshape(1, -1)])
    return dense, weight[deter:deter + stoch]


def _heads_block(heads: EnsembleMLP, dense: Tensor, sparse: tuple[Tensor, Tensor],
                 weights: tuple[Tensor, Tensor], masks: list[Tensor] | None) -> Tensor:
    """The predictions ``[K, rows, E]`` of one block of rows (``sparse``: the index into the
    one-hot columns and the value of each variable's nonzero, ``[rows, S]`` each); each hidden
    layer's ReLU mask ``[K, rows, U]`` appended to ``masks`` (when given)."""
    index, value = sparse
    h = nn.functional.embedding_bag(index, weights[1], mode="sum", per_sample_weights=value)
    h = h.addmm_(dense, weights[0]).view(dense.shape[0], heads.heads, -1).transpose(0, 1)
    for layer in heads.layers[1:]:
        if masks is not None:
            masks.append(h > 0)
        h = torch.baddbmm(layer.bias.detach(), h.relu_(), layer.weight.detach())
    return h


class _FrozenReward(torch.autograd.Function):
    @staticmethod
    def forward(ctx, deter: Tensor, stoch: Tensor, dense: Tensor,
                sparse: tuple[Tensor, Tensor], heads: EnsembleMLP, block: int) -> Tensor:
        weights = _first_layer(heads, deter.shape[1], stoch.shape[1])
        total = deter.shape[0]
        reward = torch.empty(total, dtype=torch.float32, device=deter.device)
        saved: list[list[Tensor]] = []  # per block: its masks, then its centred predictions
        for start in range(0, total, block):
            part = slice(start, start + block)
            masks: list[Tensor] = []
            predictions = _heads_block(heads, dense[part], (sparse[0][part], sparse[1][part]),
                                       weights, masks)
            mean = predictions.mean(0)
            centred = predictions.sub_(mean)
            norms = torch.linalg.vector_norm(centred, 2, dim=-1)
            reward[part] = norms.square_().sum(0)
            saved.append([*masks, centred])
        ctx.heads, ctx.saved, ctx.block = heads, saved, block
        ctx.sizes = (deter.shape[1], stoch.shape[1])
        heads_count, dims = heads.heads, heads.outputs
        return reward.div_((heads_count - 1) * dims)

    @staticmethod
    def backward(ctx, grad: Tensor):
        heads, (deter, stoch) = ctx.heads, ctx.sizes
        scale = grad.float() * (2.0 / ((heads.heads - 1) * heads.outputs))
        # transposed weights, copied contiguous, and the first layer's product per head: with
        # the views (autograd's way) these products ran at 0.5-0.7× the speed on a 2-core CPU
        first = heads.layers[0].weight.detach()[:, :deter + stoch].transpose(1, 2).contiguous()
        layers = [layer.weight.detach().transpose(1, 2).contiguous()
                  for layer in heads.layers[1:]]
        out = torch.empty(scale.shape[0], deter + stoch, dtype=scale.dtype, device=scale.device)
        for number, saved in enumerate(ctx.saved):
            part = slice(number * ctx.block, (number + 1) * ctx.block)
            *masks, g = saved
            for weight, mask in zip(reversed(layers), reversed(masks), strict=True):
                g = torch.bmm(g, weight).mul_(mask)
            block = out[part]
            torch.mm(g[0], first[0], out=block)
            for k in range(1, heads.heads):
                block.addmm_(g[k], first[k])
            block.mul_(scale[part, None])
        ctx.saved = None
        return out[:, :deter], out[:, deter:], None, None, None, None


class Disagreement(nn.Module):
    """``K`` vectorised heads predicting the next (endogenous) embedding.

    Args:
        config: the agent config (reads ``intrinsic`` and ``optim``).
        world_model: gives the feature and embedding sizes of its ``endo`` branch.
        action_size: ``A``.
        scaler: fp16 grad scaler or ``None``.
    """

    def __init__(self, config: PluginConfig, world_model: WorldModel, action_size: int,
                 scaler=None):
        super().__init__()
        settings = config.intrinsic
        self.feat_size = world_model.endo.feat_size
        self.action_size = action_size
        self.target = settings.target
        rssm = world_model.endo.rssm
        self.embed_size = (world_model.endo.encoder.outputs if self.target == "embedding"
                           else rssm.stoch * rssm.classes)
        self.action_input = settings.action_input
        inputs = self.feat_size + (action_size if self.action_input else 0)
        self.heads = EnsembleMLP(settings.heads, inputs, self.embed_size, settings.layers,
                                 settings.units, ACTIVATIONS[settings.head_activation])
        self.head_loss = settings.head_loss
        self.norm = StreamNorm(settings.momentum) if settings.normalize else None
        self.scale = settings.scale
        optim = config.optim
        self.optimizer = Optimizer.from_config("intrinsic", self.heads.parameters(), optim,
                                               optim.intrinsic_lr, scaler)

    def optimizers(self) -> dict[str, Optimizer]:
        """``{"intrinsic": ...}`` for checkpoints."""
        return {"intrinsic": self.optimizer}

    def predict(self, feat: Tensor, action: Tensor) -> Tensor:
        """Predicted next embeddings ``[K, ..., E]`` from ``[..., F]`` and ``[..., A]`` (the
        action is left out with ``action_input=false``)."""
        check_shape("intrinsic feat", feat, (*feat.shape[:-1], self.feat_size))
        check_shape("intrinsic action", action, (*feat.shape[:-1], self.action_size))
        if not self.action_input:
            return self.heads(feat)
        return self.heads(torch.cat([feat, action.to(feat.dtype)], -1))

    def loss(self, data: Batch, output: WorldModelOutput) -> Tensor:
        """The heads' loss on the valid pairs of the batch: the mean over heads and pairs of
        the error's L2 norm (``head_loss="norm"``), or the sum over heads of each head's mean
        squared error (``"mse"``)."""
        endo = output.observed["endo"]
        feat = endo.post.feat()[:, :-1].detach()
        target = (endo.embed if self.target == "embedding" else endo.post.stoch.flatten(-2))
        target = target[:, 1:].detach().float()
        predictions = self.predict(feat, data.action[:, 1:])
        return heads_loss(predictions, target, ~data.is_first[:, 1:], self.head_loss)

    def update(self, data: Batch, output: WorldModelOutput) -> dict[str, Tensor]:
        """One optimiser step of the heads on replay (no gradient reaches the world model)."""
        return self.optimizer.step(self.loss(data, output))

    def fast(self, imagined: Imagined) -> bool:
        """Whether :meth:`reward` takes imagination's fast path (:func:`frozen_reward`): the
        heads frozen (behaviour learning, :func:`~seex.nets.optim.frozen`), ReLU and reading
        the action, no autocast, ``H ≥ 2`` and a one-hot ``stoch``, :meth:`predict` not
        overridden; index 0 of the states is the gradient-stopped start
        (:meth:`~seex.behavior.ActorCritic.update`'s contract)."""
        endo = imagined.endo
        return (type(self).predict is Disagreement.predict and self.action_input
                and self.heads.activation is nn.functional.relu and imagined.action.shape[1] >= 2
                and not any(p.requires_grad for p in self.heads.parameters())
                and not torch.is_autocast_enabled(endo.deter.device.type)
                and bool(is_one_hot(endo.stoch)))

    def reward(self, imagined: Imagined) -> Tensor:
        """Intrinsic reward of each imagined transition ``[N, H]`` (differentiable in the
        states, for the actor's dynamics gradients; the heads' action input is detached).
        Imagination's fast path where it applies (:meth:`fast`), the plain one otherwise."""
        action = imagined.action.detach()
        if self.fast(imagined):
            endo = imagined.endo
            with torch.no_grad():  # the detached start state and action: no gradient
                first = frozen_reward(self.heads, endo.map(lambda x: x[:, :1]), action[:, :1])
            rest = frozen_reward(self.heads, endo.map(lambda x: x[:, 1:-1]), action[:, 1:])
            reward = torch.cat([first, rest], 1)
        else:
            reward = disagreement(self.predict(imagined.endo.feat()[:, :-1], action))
        if self.norm is not None:
            reward = self.norm(reward)
        return self.scale * reward
