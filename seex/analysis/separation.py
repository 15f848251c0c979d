"""How well SeeX's learned mask separates the agent from everything else.

:func:`separation_scores` rolls the world model's posterior over fresh episodes and compares
the final mask ``m`` with the environment's ground-truth masks, which exist only for
evaluation (nothing in training reads them):

* ``mask_iou``: IoU of ``mean_c(m) > 0.5`` (the 3 mask channels averaged, then thresholded)
  with ``info["agent_mask"]``;
* ``soft_iou``: threshold-free ``Σ min(m̄, g) / Σ max(m̄, g)`` with ``m̄ = mean_c(m)`` and the
  binary ground truth ``g`` (equals the IoU when ``m̄`` is binary);
* ``agent_area``: mean fraction of agent pixels (the IoU an all-ones mask would score);
* ``mask_area``: mean fraction of pixels with ``m̄ > 0.5``;
* ``distractor_iou``: IoU of the binary mask with ``info["distractor_mask"]`` (the look-alike
  object of ``toy_reach``), when the environment provides one, and ``objects_iou``: its IoU
  with agent ∪ look-alike (high when the mask splits what moves from the background without
  telling the agent from the look-alike).

Intersections and unions are pooled over every frame of every episode (so frames where the
agent is small weigh less, and no frame is undefined).

For benchmarks and learning tests, :func:`collect_episodes`, :class:`EpisodeSet` and
:func:`fit_world_model` train only the world model on a small fixed data set of episodes with
uniformly sampled chunks — a fitting loop, not an RL loop (that lives in ``seex.run``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from seex.nets.distributions import categorical_kl
from seex.world_model.contingency import (
    SCORES,
    action_spread,
    changed_pixels,
    transitions,
)
from seex.world_model.data import Batch

TRAIN_KEYS = ("image", "action", "reward", "is_first", "is_terminal")
TRUTH_KEYS = ("agent_mask", "distractor_mask")


def collect_episodes(env: Any, episodes: int, seed: int, agent: Any = None,
                     mode: str = "train") -> list[dict[str, np.ndarray]]:
    """Run whole episodes and return them as arrays with a leading time axis ``[L + 1, ...]``.

    Step ``t`` holds ``o_t``, ``a_{t-1}`` (zeros at the first step), ``r_t``, the flags, and
    the ground-truth masks of ``o_t`` (for scoring only).

    Args:
        env: a ``seex.envs`` environment.
        episodes: how many.
        seed: seeds the first reset and the random policy.
        agent: act with ``agent.act`` (``mode``); ``None`` = uniform random actions.
        mode: ``"train"`` (sampled actions) or ``"eval"`` (mean actions) for the agent.
    """
    rng = np.random.default_rng(seed)
    space = env.action_space
    found = []
    for index in range(episodes):
        obs, info = env.reset(seed=seed + index)
        steps = [_step(obs, info, np.zeros(space.shape, np.float32), 0.0, True, False)]
        state, done = None, False
        while not done:
            if agent is None:
                action = rng.uniform(space.low, space.high).astype(np.float32)
            else:
                batch = {"image": obs["image"][None], "is_first": np.array([len(steps) == 1])}
                action, state = agent.act(batch, state, mode=mode)
                action = action[0]
            obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            steps.append(_step(obs, info, action, reward, False, terminated))
        found.append({key: np.stack([s[key] for s in steps]) for key in steps[0]})
    return found


def _step(obs: dict, info: dict, action: np.ndarray, reward: float, first: bool,
          terminal: bool) -> dict[str, np.ndarray]:
    step = {"image": obs["image"], "action": np.asarray(action, np.float32),
            "reward": np.float32(reward), "is_first": np.bool_(first),
            "is_terminal": np.bool_(terminal)}
    for key in TRUTH_KEYS:
        if key in info:
            step[key] = np.asarray(info[key], bool)
    return step


class EpisodeSet:
    """A fixed set of episodes with uniform sampling of ``[B, T]`` chunks (training keys only).

    Args:
        episodes: output of :func:`collect_episodes`.
        seed: seed of the sampler.
    """

    def __init__(self, episodes: list[dict[str, np.ndarray]], seed: int = 0):
        self.episodes = [{k: e[k] for k in TRAIN_KEYS} for e in episodes]
        self.rng = np.random.default_rng(seed)

    def sample(self, batch: int, length: int) -> dict[str, torch.Tensor]:
        """``batch`` chunks of ``length`` steps: CPU tensors ``[B, T, ...]`` (replay format).

        Each chunk starts a fresh latent state (``is_first[:, 0] = True``, zero action).
        """
        lengths = np.array([len(e["image"]) for e in self.episodes])
        chunks = lengths - length + 1
        if (chunks <= 0).all():
            raise ValueError(f"no episode has {length} steps (lengths {sorted(set(lengths))})")
        chunks = np.maximum(chunks, 0)
        which = self.rng.choice(len(chunks), size=batch, p=chunks / chunks.sum())
        starts = (self.rng.random(batch) * chunks[which]).astype(int)
        out = {key: torch.from_numpy(np.stack([self.episodes[e][key][s:s + length]
                                               for e, s in zip(which, starts, strict=True)]))
               for key in TRAIN_KEYS}
        out["is_first"][:, 0] = True
        out["action"][:, 0] = 0.0
        return out


def fit_world_model(agent: Any, data: EpisodeSet, updates: int,
                    callback: Callable[[int, dict[str, float]], None] | None = None,
                    every: int = 100) -> None:
    """Train only the agent's world model for ``updates`` steps on ``data``, after its
    pre-warm (``agent.prewarm``, as a run does before its first update; nothing for an agent
    updated before or without one).

    Args:
        agent: a SeeX (or any) agent from ``make_agent``.
        data: the episodes.
        updates: number of updates (the zero-action control is the agent's own
            ``world_model.zero_actions`` switch, not a change of the data).
        callback: called as ``callback(update, metrics)`` every ``every`` updates and at the end.
        every: callback period.
    """
    config = agent.config
    agent.prewarm(lambda: data.sample(config.batch_size, config.batch_length))  # as a run does
    for update in range(1, updates + 1):
        batch = data.sample(config.batch_size, config.batch_length)
        metrics = agent.update(batch, reward="intrinsic", world_model_only=True)
        if callback is not None and (update % every == 0 or update == updates):
            callback(update, metrics)


def episode_batch(episode: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    """One episode as a ``[1, L + 1, ...]`` batch of the training keys."""
    return {key: torch.from_numpy(episode[key][None]) for key in TRAIN_KEYS}


@torch.no_grad()
def episode_parts(agent: Any,
                  episode: dict[str, np.ndarray]) -> tuple[Batch, dict[str, torch.Tensor]]:
    """One episode through the world model's posteriors: the prepared batch and
    :meth:`decode_parts` (``endo``, ``exo``, ``mask``, ``recon``), each ``[1, L + 1, ...]``."""
    data: Batch = agent.prepare(episode_batch(episode))
    world_model = agent.world_model
    with agent.autocast():
        return data, world_model.decode_parts(world_model.observe(data))


def episode_masks(agent: Any, episode: dict[str, np.ndarray]) -> np.ndarray:
    """The world model's final mask, channel-averaged, over one episode ``[L + 1, 64, 64]``."""
    parts = episode_parts(agent, episode)[1]
    return parts["mask"][0].float().mean(1).cpu().numpy()


def score_masks(mask: np.ndarray, truth: dict[str, np.ndarray]) -> dict[str, float]:
    """Scores of soft masks ``[N, 64, 64]`` in [0, 1] against ground truths ``[N, 64, 64]``."""
    binary = mask > 0.5
    agent = truth["agent_mask"]
    scores = {"mask_iou": _iou(binary, agent),
              "soft_iou": float(np.minimum(mask, agent).sum() / max(np.maximum(mask, agent).sum(),
                                                                    1e-8)),
              "agent_area": float(agent.mean()), "mask_area": float(binary.mean())}
    if "distractor_mask" in truth:
        scores["distractor_iou"] = _iou(binary, truth["distractor_mask"])
        # both discs: a mask that splits "what moves" from the background without telling
        # the agent from its look-alike scores high here and ≈ ½ on mask_iou
        scores["objects_iou"] = _iou(binary, agent | truth["distractor_mask"])
    return scores


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def separation_scores(agent: Any, env: Any, episodes: int, seed: int,
                      policy: str = "agent") -> dict[str, float]:
    """Roll the world model over fresh episodes and score its mask (module docstring).

    Args:
        agent: a SeeX agent (separated world model).
        env: an environment whose ``info`` has ``agent_mask`` (and maybe ``distractor_mask``).
        episodes: number of fresh episodes.
        seed: seed of their resets (and of the random policy).
        policy: ``"agent"`` (the agent's exploration policy, sampled) or ``"random"``.

    Returns:
        ``{"mask_iou", "soft_iou", "agent_area", "mask_area"[, "distractor_iou",
        "objects_iou"]}``.
    """
    rollouts = separation_rollouts(agent, env, episodes, seed, policy)
    return score_rollouts(agent, rollouts)


def separation_rollouts(agent: Any, env: Any, episodes: int, seed: int,
                        policy: str) -> list[dict[str, np.ndarray]]:
    """Fresh episodes for scoring a SeeX agent's mask (``policy``: ``agent`` or ``random``)."""
    if policy not in ("agent", "random"):
        raise ValueError(f"policy must be 'agent' or 'random', got {policy!r}")
    if not hasattr(agent.world_model, "mixer"):
        raise ValueError("separation needs the separated world model (agent name 'seex')")
    return collect_episodes(env, episodes, seed, agent if policy == "agent" else None)


def separation_report(agent: Any, env: Any, episodes: int, seed: int,
                      policy: str = "agent") -> dict[str, float]:
    """What ``seex analyze separation`` reports: :func:`separation_scores`, the
    :func:`action_information` of the endogenous prior (``action_nats``, ``endo_kl``,
    ``endo_kl_shuffled``), the :func:`region_errors` (which branch draws what) and, for a model
    with a contingency head, its :func:`contingency_scores`, all on the same fresh episodes."""
    rollouts = separation_rollouts(agent, env, episodes, seed, policy)
    return {**score_rollouts(agent, rollouts), **action_information(agent, rollouts, seed),
            **region_errors(agent, rollouts), **contingency_scores(agent, rollouts)}


STRIP_ROWS = ("obs", "recon", "endo", "exo", "mask")
"""Rows of :func:`separation_strip` above the true mask: o, ô, ô⁺, ô⁻, m."""


def separation_strip(agent: Any, episode: dict[str, np.ndarray], frames: int = 12) -> np.ndarray:
    """One episode as a picture ``uint8 [6 · 64, frames · 64, 3]``: rows o, ô, ô⁺, ô⁻, m and
    the true agent mask, ``frames`` evenly spaced columns."""
    strips = agent.reconstruct(episode_batch(episode))
    truth = np.repeat(episode["agent_mask"][..., None], 3, -1).astype(np.uint8) * 255
    rows = [strips[key] for key in STRIP_ROWS] + [truth]
    step = max(1, len(truth) // frames)
    return np.concatenate([np.concatenate(list(row[::step][:frames]), 1) for row in rows], 0)


def score_rollouts(agent: Any, rollouts: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """:func:`score_masks` of the world model's masks over episodes already collected."""
    masks = np.concatenate([episode_masks(agent, e) for e in rollouts])
    keys = [k for k in TRUTH_KEYS if k in rollouts[0]]
    truth = {k: np.concatenate([e[k] for e in rollouts]) for k in keys}
    return score_masks(masks, truth)


@torch.no_grad()
def region_errors(agent: Any, rollouts: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """Which branch draws what: per-frame squared errors of each image, split by region.

    For every region ``R`` (``agent``: ``info["agent_mask"]``; ``lookalike``:
    ``info["distractor_mask"]`` when present; ``rest``: every other pixel) and every image
    ``X`` (``endo`` ô⁺, ``exo`` ô⁻, ``recon`` the mixed ô), ``err_<X>_<R>`` is the mean over
    frames of ``½ Σ_{pixels ∈ R, channels} (X - o)²`` — the region's share of ``-ln N(o; X, 1)``
    — and ``mask_<R>`` is the mean of ``m̄`` over the region's pixels. A branch that draws a
    region has a small error there; the mask should follow the lower one. Evaluation only: the
    ground truth is read here, never in training.
    """
    sums: dict[str, float] = {}
    frames = 0
    for episode in rollouts:
        data, parts = episode_parts(agent, episode)
        target = data.image[0].float()
        regions = truth_regions(episode)
        mask = parts["mask"][0].float().mean(1).cpu()
        for image in ("endo", "exo", "recon"):
            error = 0.5 * (parts[image][0].float() - target).square().sum(1).cpu()
            for name, region in regions.items():
                key = f"err_{image}_{name}"
                sums[key] = sums.get(key, 0.0) + float(error[region].sum())
        for name, region in regions.items():
            sums[f"mask_{name}"] = sums.get(f"mask_{name}", 0.0) + float(mask[region].sum())
            sums[f"pixels_{name}"] = sums.get(f"pixels_{name}", 0.0) + float(region.sum())
        frames += len(target)
    result = {k: v / frames for k, v in sums.items() if k.startswith("err_")}
    for name in [k[len("pixels_"):] for k in sums if k.startswith("pixels_")]:
        result[f"mask_{name}"] = sums[f"mask_{name}"] / max(sums[f"pixels_{name}"], 1.0)
    return result


def truth_regions(episode: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    """The ground-truth regions of an episode's frames, bool ``[L + 1, 64, 64]`` each:
    ``agent``, ``lookalike`` (when the environment has one) and ``rest``."""
    regions = {"agent": torch.from_numpy(episode["agent_mask"])}
    if "distractor_mask" in episode:
        regions["lookalike"] = torch.from_numpy(episode["distractor_mask"])
    regions["rest"] = ~torch.stack(list(regions.values())).any(0)
    return regions


@torch.no_grad()
def contingency_scores(agent: Any, rollouts: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """The contingency head's per-pixel score on each region (``{}`` without the head).

    For every region ``R`` of :func:`truth_regions` (frames ``1 … L``, the frames ``g`` reads
    with their predecessors): ``contingency_expected_<R>`` and ``contingency_pointwise_<R>``,
    the mean of each score (``Contingency.score``, nats: the pixel head's ``score`` or the
    mixture head's ``mixture_score``, whose pointwise score is the responsibility) over the
    region's pixels, and ``contingency_target_<R>``, the share of the region's changed pixels
    that the model's own score labels endogenous. Every episode is scored against the spread of the
    actions pooled over all the rollouts (as training scores a batch of many episodes against
    the batch's spread), not against its own. With the actions as the world model sees them
    (zeros under ``world_model.zero_actions``). Evaluation only.
    """
    world_model = agent.world_model
    term = getattr(world_model, "contingency", None)
    if term is None:
        return {}
    pairs = []
    for episode in rollouts:
        data: Batch = agent.prepare(episode_batch(episode))
        pairs.append(transitions(data.image, world_model.seen_actions(data), data.is_first))
    taken = torch.cat([p[2][p[3] > 0] for p in pairs])  # [M, A]: every pair inside an episode
    spread = action_spread(taken[None], torch.ones(1, len(taken), device=taken.device))
    sums: dict[str, float] = {}
    for episode, (now, before, taken, inside) in zip(rollouts, pairs, strict=True):
        with agent.autocast():
            outputs = term.head(now, before)
        values = {kind: term.score(outputs, taken, inside, kind, spread) for kind in SCORES}
        labelled = term.label(values[term.kind], spread[1])[0].cpu().bool()
        values = {kind: value[0].cpu() for kind, value in values.items()}
        changed = changed_pixels(now, before, term.change)[0].cpu()
        for name, region in truth_regions(episode).items():
            region = region[1:]
            for kind, value in values.items():
                key = f"contingency_{kind}_{name}"
                sums[key] = sums.get(key, 0.0) + float(value[region].sum())
            sums[f"pixels_{name}"] = sums.get(f"pixels_{name}", 0.0) + float(region.sum())
            sums[f"labelled_{name}"] = (sums.get(f"labelled_{name}", 0.0)
                                        + float((labelled & changed & region).sum()))
            sums[f"changed_{name}"] = (sums.get(f"changed_{name}", 0.0)
                                       + float((changed & region).sum()))
    result = {}
    for name in [k[len("pixels_"):] for k in sums if k.startswith("pixels_")]:
        for kind in SCORES:
            key = f"contingency_{kind}_{name}"
            result[key] = sums[key] / max(sums[f"pixels_{name}"], 1.0)
        result[f"contingency_target_{name}"] = (sums[f"labelled_{name}"]
                                                / max(sums[f"changed_{name}"], 1.0))
    return result


@torch.no_grad()
def action_information(agent: Any, episodes: list[dict[str, np.ndarray]],
                       seed: int = 0) -> dict[str, float]:
    """How much the endogenous prior relies on the actions, in nats per step.

    The mean ``KL(post⁺ ‖ prior⁺)`` over the episodes with the actions as taken
    (``endo_kl``) and with the same actions shuffled in time (``endo_kl_shuffled``); their
    difference ``action_nats`` is what the actions tell the endogenous branch about the next
    observation (0 for a prior that ignores them). Both variants use the same sampling noise
    (the global RNG is left as it was). No ground truth is read.
    """
    rng = np.random.default_rng(seed)
    endo = agent.world_model.endo
    cuda = [agent.device] if agent.device.type == "cuda" else []
    values: dict[str, list[float]] = {"endo_kl": [], "endo_kl_shuffled": []}
    for episode in episodes:
        batch = episode_batch(episode)
        shuffled = {**batch, "action": batch["action"].clone()}
        order = torch.from_numpy(rng.permutation(batch["action"].shape[1] - 1) + 1)
        shuffled["action"][0, 1:] = batch["action"][0, order]
        noise = int(rng.integers(2**31))
        for key, variant in (("endo_kl", batch), ("endo_kl_shuffled", shuffled)):
            # the same sampling noise for both variants: only the actions differ
            with torch.random.fork_rng(devices=cuda), agent.autocast():
                torch.manual_seed(noise)
                observed = endo.observe(agent.prepare(variant))
            kl = categorical_kl(observed.post.logits.float(), observed.prior.logits.float())
            values[key].append(float(kl.mean()))
    result = {key: float(np.mean(v)) for key, v in values.items()}
    result["action_nats"] = result["endo_kl_shuffled"] - result["endo_kl"]
    return result
