"""Model uncertainty on collected states (paper §5.2, Table 1).

States are collected by running whole episodes with a policy (uniform random actions, the
snapshot's own exploration policy, or another snapshot's), then filtered by the snapshot's world
model. Each transition ``t → t + 1`` of an episode gives, per branch, the posterior feature
``s_t``, the action ``a_t`` taken in it and the next embedding ``h_{t+1} = E(o_{t+1})``. The
first ``states`` transitions are kept. Uncertainties are reported as mean ± std (population)
over those states, per snapshot:

* ``U(s+)`` (SeeX) and ``U(z)`` (Plan2Explore): the snapshot's own intrinsic module — ``K``
  heads predicting ``h_{t+1}`` from ``(s_t, a_t)`` — evaluated on the collected transitions:
  ``mean_e Var_k μ_k(s_t, a_t)[e]``, the intrinsic reward *before* its running normalisation.
  Other agents (Dreamer, the baselines) have no such ensemble: they get the refit and KL rows.
* ``U(s-)`` (SeeX): the same ensemble-variance measure on the exogenous branch. SeeX trains no
  ensemble on ``s⁻``, so one is fitted here: ``K`` heads of the snapshot's intrinsic
  architecture (layers, units, activation, loss, learning rate) predicting
  ``h⁻_{t+1} = E⁻(o_{t+1})`` from ``s⁻_t`` alone (the exogenous transition takes no action,
  Def. 2.1), trained for ``fit_updates`` Adam steps on a *separate* set of ``fit_states``
  transitions collected with the same policy (other episode seeds), then evaluated on the
  collected states.
  Why this and not the exogenous prior/posterior disagreement: Table 1 puts ``U(s+)``,
  ``U(s-)`` and ``U(z)`` on one scale and the paper's claim ``U(s+) < U(z) < U(s-)`` compares
  them, which only means something for one measure; §5.2's remark that the uncertainty "is
  concentrated in q_θ⁻ and p_θ⁻" says where it lives (the exogenous branch), not how it is
  measured. The prior/posterior disagreement is reported too, as ``KL(s-)`` (below).
* ``U(s+) refit`` / ``U(z) refit``: the fitting protocol of ``U(s-)`` applied to the endogenous
  (or only) branch with its action — a control: if ``U(s-)`` exceeds ``U(s+) refit`` too, the
  gap comes from the branch and not from how the heads were trained.
* ``KL(s+)``, ``KL(s-)``, ``KL(z)``: each branch's ``KL(post_{t+1} ‖ prior_{t+1})`` in nats
  (summed over the stochastic variables), the world model's own prior/posterior disagreement.

The raw values depend on the embedding's scale, so every ensemble measure also reports
``target_var``: the variance of its targets over the states (mean over dims).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from seex.analysis.separation import collect_episodes, episode_batch
from seex.intrinsic.disagreement import ACTIVATIONS, Disagreement, disagreement, heads_loss
from seex.nets import EnsembleMLP
from seex.nets.distributions import categorical_kl

#: What each branch is called in Table 1, by world model.
BRANCH_SYMBOLS = {"separated": {"endo": "s+", "exo": "s-"}, "single": {"endo": "z"}}


@dataclass
class Transitions:
    """Transitions ``t → t + 1`` seen through a world model (``N`` of them).

    Attributes:
        feat: per branch, posterior features ``s_t`` ``[N, F]``.
        next_embed: per branch, the next embedding ``h_{t+1}`` ``[N, E]``.
        kl: per branch, ``KL(post_{t+1} ‖ prior_{t+1})`` ``[N]``.
        action: the action ``a_t`` taken in ``s_t`` ``[N, A]``.
    """

    feat: dict[str, Tensor]
    next_embed: dict[str, Tensor]
    kl: dict[str, Tensor]
    action: Tensor

    def __len__(self) -> int:
        return int(self.action.shape[0])

    def head(self, count: int) -> Transitions:
        """The first ``count`` transitions."""
        def cut(values: dict[str, Tensor]) -> dict[str, Tensor]:
            return {k: v[:count] for k, v in values.items()}

        return Transitions(cut(self.feat), cut(self.next_embed), cut(self.kl),
                           self.action[:count])

    @staticmethod
    def concat(parts: list[Transitions]) -> Transitions:
        """Concatenate along the transition axis."""
        def join(field: str) -> dict[str, Tensor]:
            return {k: torch.cat([getattr(p, field)[k] for p in parts]) for k in parts[0].feat}

        return Transitions(feat=join("feat"), next_embed=join("next_embed"), kl=join("kl"),
                           action=torch.cat([p.action for p in parts]))


@torch.no_grad()
def episode_transitions(agent: Any, episode: dict[str, np.ndarray]) -> Transitions:
    """Filter one episode ``[L + 1, ...]`` through the world model: ``L`` transitions."""
    data = agent.prepare(episode_batch(episode))
    with agent.autocast():
        observed = agent.world_model.observe(data)
    feat, embed, kl = {}, {}, {}
    for name, seen in observed.items():
        feat[name] = seen.post.feat()[0, :-1].float()
        embed[name] = seen.embed[0, 1:].float()
        kl[name] = categorical_kl(seen.post.logits[0, 1:], seen.prior.logits[0, 1:])
    return Transitions(feat=feat, next_embed=embed, kl=kl, action=data.action[0, 1:].float())


def collect_transitions(agent: Any, env: Any, states: int, seed: int,
                        actor: Any = None) -> tuple[Transitions, int]:
    """Run episodes until ``states`` transitions are seen; keep exactly that many.

    Args:
        agent: whose world model filters the episodes.
        env: the environment.
        states: transitions wanted.
        seed: episode ``i`` is reset with ``seed + i`` (and so is its random policy).
        actor: an agent whose exploration policy acts (sampled actions); ``None`` = uniform
            random actions.

    The torch RNG (posterior samples, sampled actions) is seeded with ``seed`` inside and
    restored after, so the same arguments give the same transitions.

    Returns:
        ``(transitions, episodes used)``.
    """
    if states <= 0:
        raise ValueError(f"states must be > 0, got {states}")
    parts, total = [], 0
    devices = [agent.device] if agent.device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):  # sampled posteriors and actions: seeded
        torch.manual_seed(seed)
        while total < states:
            episode = collect_episodes(env, 1, seed + len(parts), actor)[0]
            parts.append(episode_transitions(agent, episode))
            total += len(parts[-1])
    return Transitions.concat(parts).head(states), len(parts)


def fit_heads(inputs: Tensor, targets: Tensor, heads: int, layers: int, units: int,
              lr: float, updates: int, batch: int = 256, seed: int = 0,
              loss: str = "norm", activation: str = "relu") -> EnsembleMLP:
    """Fit ``heads`` MLPs to predict ``targets [N, E]`` from ``inputs [N, I]`` (Adam).

    Every head sees the same mini-batches and the heads are the intrinsic module's (its
    ``activation``, ``"relu"`` or ``"elu"``, and its loss
    :func:`~seex.intrinsic.disagreement.heads_loss`: ``"norm"`` or ``"mse"``); they differ by
    their independent initialisation. The global torch RNG is left as it was.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = EnsembleMLP(heads, inputs.shape[-1], targets.shape[-1], layers, units,
                            ACTIVATIONS[activation])
    model = model.to(inputs.device)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    generator = torch.Generator().manual_seed(seed)
    size = min(batch, len(inputs))
    for _ in range(updates):
        index = torch.randint(0, len(inputs), (size,), generator=generator).to(inputs.device)
        every = torch.ones(size, dtype=torch.bool, device=inputs.device)
        value = heads_loss(model(inputs[index]), targets[index], every, loss)
        optimizer.zero_grad(set_to_none=True)
        value.backward()
        optimizer.step()
    return model


def statistics(values: Tensor) -> dict[str, float]:
    """Mean, std (population), median, min and max of per-state values ``[N]``."""
    x = values.detach().double().cpu().numpy()
    return {"mean": float(x.mean()), "std": float(x.std()), "median": float(np.median(x)),
            "min": float(x.min()), "max": float(x.max())}


def target_variance(targets: Tensor) -> float:
    """Variance of the targets over the states, averaged over dims."""
    return float(targets.double().var(0, unbiased=False).mean())


@torch.no_grad()
def pretrained_uncertainty(agent: Any, data: Transitions) -> Tensor:
    """Disagreement of the snapshot's intrinsic heads on ``(s_t, a_t)``: ``[N]`` (unnormalised)."""
    feat = data.feat["endo"].to(agent.device)
    predictions = agent.intrinsic.predict(feat, data.action.to(agent.device))
    return disagreement(predictions).float().cpu()


def refit_uncertainty(agent: Any, fit: Transitions, data: Transitions, branch: str,
                      updates: int, seed: int) -> Tensor:
    """Disagreement of heads fitted on ``fit`` for one branch, evaluated on ``data``: ``[N]``.

    The endogenous branch's heads read ``(s_t, a_t)`` (``s_t`` alone when the snapshot's heads
    do, ``intrinsic.action_input=false``), the exogenous branch's ``s_t`` only.
    """
    config = agent.config
    action = branch == "endo" and config.intrinsic.action_input

    def inputs(t: Transitions) -> Tensor:
        parts = [t.feat[branch]] + ([t.action] if action else [])
        return torch.cat(parts, -1).to(agent.device)

    model = fit_heads(inputs(fit), fit.next_embed[branch].to(agent.device),
                      config.intrinsic.heads, config.intrinsic.layers, config.intrinsic.units,
                      config.optim.intrinsic_lr, updates, seed=seed,
                      loss=config.intrinsic.head_loss,
                      activation=config.intrinsic.head_activation)
    with torch.no_grad():
        return disagreement(model(inputs(data))).float().cpu()


def measure(values: Tensor, description: str, targets: Tensor | None = None) -> dict[str, Any]:
    """One measure's entry of the output: statistics, description and target variance."""
    entry: dict[str, Any] = {**statistics(values), "measure": description}
    if targets is not None:
        entry["target_var"] = target_variance(targets)
    return entry


def uncertainty_measures(agent: Any, data: Transitions, fit: Transitions, updates: int,
                         seed: int = 0) -> dict[str, dict[str, Any]]:
    """Every measure of the module docstring for one snapshot, keyed ``U(s+)``, ``KL(s-)``, ....

    Args:
        agent: the snapshot's agent.
        data: the collected transitions the measures are evaluated on.
        fit: separate transitions the refitted heads are trained on.
        updates: Adam steps of each refit.
        seed: seed of the refitted heads.
    """
    kind = "separated" if "exo" in data.feat else "single"
    symbols = BRANCH_SYMBOLS[kind]
    heads = agent.config.intrinsic.heads
    out: dict[str, dict[str, Any]] = {}
    endo = symbols["endo"]
    if isinstance(getattr(agent, "intrinsic", None), Disagreement):  # SeeX, Plan2Explore
        out[f"U({endo})"] = measure(
            pretrained_uncertainty(agent, data),
            f"variance across the snapshot's {heads} intrinsic heads of the predicted next "
            f"embedding from ({endo}_t, a_t), mean over dims, before reward normalisation",
            data.next_embed["endo"])
    for branch, symbol in symbols.items():
        exo = branch == "exo"
        name = f"U({symbol})" if exo else f"U({symbol}) refit"
        reads = f"{symbol}_t" if exo else f"({symbol}_t, a_t)"
        out[name] = measure(
            refit_uncertainty(agent, fit, data, branch, updates, seed),
            f"variance across {heads} heads fitted here ({updates} Adam steps on {len(fit)} "
            f"other transitions) predicting the next {branch} embedding from {reads}",
            data.next_embed[branch])
        out[f"KL({symbol})"] = measure(
            data.kl[branch], f"KL(posterior || prior) of the {branch} branch at t+1, nats")
    return out


def headline(measures: dict[str, Any]) -> list[str]:
    """The Table 1 measures present, in the paper's order."""
    return [name for name in ("U(s+)", "U(s-)", "U(z)") if name in measures]


def snapshot_uncertainty(agent: Any, env: Any, states: int, seed: int, actor: Any,
                         fit_states: int, fit_updates: int,
                         progress: Callable[[str], None] = lambda text: None) -> dict[str, Any]:
    """Collect states with ``actor`` and compute :func:`uncertainty_measures` on them.

    The fitting transitions come from episodes seeded ``seed + 100_000 + i`` (disjoint from
    the evaluated ones, ``seed + i``).
    """
    progress(f"collecting {states} states")
    data, episodes = collect_transitions(agent, env, states, seed, actor)
    progress(f"collecting {fit_states} fitting states")
    fit, fit_episodes = collect_transitions(agent, env, fit_states, seed + 100_000, actor)
    progress("fitting heads")
    measures = uncertainty_measures(agent, data, fit, fit_updates, seed)
    return {"states": len(data), "episodes": episodes, "fit_states": len(fit),
            "fit_episodes": fit_episodes, "fit_updates": fit_updates,
            "headline": headline(measures), "measures": measures}
