"""Distributions as small functions and classes: categorical latents, the actor, likelihoods.

* :func:`categorical_logits` mixes 1 % (``unimix``) of a uniform distribution into categorical
  logits (DreamerV3's trick; off by default as in DreamerV2 / URLB-pixels).
* :func:`sample_one_hot` draws one-hot samples with straight-through gradients:
  ``sample + probs - stop_grad(probs)``.
* :func:`categorical_kl` is KL(p ‖ q) between two sets of ``S`` independent categoricals.
* :class:`TanhNormal` and :class:`TruncNormal` are the actor's two distributions: a Normal
  squashed by ``tanh``, and URLB-pixels' ``trunc_normal`` (a Normal around ``tanh(x)``, its
  samples clipped to the action box). ``rsample`` of both returns the action and a log-density
  whose negative is the entropy bonus; ``action_cdf`` gives both the same footing in action
  space, for :func:`action_entropy`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


def categorical_logits(logits: Tensor, unimix: float) -> Tensor:
    """Logits of ``(1 - unimix) * softmax(logits) + unimix / C`` (unchanged when unimix = 0).

    Args:
        logits: ``[..., S, C]``.
        unimix: weight of the uniform distribution in [0, 1).
    """
    if unimix <= 0.0:
        return logits
    probs = logits.softmax(-1)
    probs = (1.0 - unimix) * probs + unimix / logits.shape[-1]
    return probs.log()


def sample_one_hot(logits: Tensor, uniform: Tensor | None = None) -> Tensor:
    """One-hot sample ``[..., S, C]`` with straight-through gradients to the probabilities.

    Sampling uses the Gumbel-max trick (one argmax, cheaper than ``torch.multinomial``) on
    uniform noise ``[..., S, C]``: ``uniform`` if given (drawn earlier, e.g. to keep the order
    of the random stream), else ``torch.rand_like`` of the probabilities.
    """
    probs = logits.float().softmax(-1)
    uniform = (torch.rand_like(probs) if uniform is None else uniform).clamp(1e-20, 1.0)
    index = (probs.log() - (-uniform.log()).log()).argmax(-1)
    sample = nn.functional.one_hot(index, probs.shape[-1]).to(probs.dtype)
    return sample + probs - probs.detach()


def mode_one_hot(logits: Tensor) -> Tensor:
    """The most likely class of each variable, one-hot ``[..., S, C]`` (no gradient)."""
    index = logits.argmax(-1)
    return nn.functional.one_hot(index, logits.shape[-1]).to(logits.dtype)


def categorical_kl(p_logits: Tensor, q_logits: Tensor) -> Tensor:
    """KL(p ‖ q) summed over the ``S`` variables: ``[..., S, C]`` × 2 → ``[...]``."""
    p_log = p_logits.float().log_softmax(-1)
    q_log = q_logits.float().log_softmax(-1)
    return (p_log.exp() * (p_log - q_log)).sum((-2, -1))


def categorical_entropy(logits: Tensor) -> Tensor:
    """Entropy summed over the ``S`` variables: ``[..., S, C]`` → ``[...]``."""
    log_p = logits.float().log_softmax(-1)
    return -(log_p.exp() * log_p).sum((-2, -1))


def gaussian_nll(target: Tensor, mean: Tensor, dims: int) -> Tensor:
    """Negative log-likelihood of a unit-variance Normal, without its constant.

    ``0.5 * sum((target - mean) ** 2)`` over the last ``dims`` dims: ``[..., *event]`` →
    ``[...]``. (The dropped constant ``0.5 * log(2π)`` per entry has no gradient.)
    """
    error = (target.float() - mean.float()).square()
    return 0.5 * error.flatten(-dims).sum(-1)


#: Bins per action dimension of :func:`action_entropy`: width 0.1 on [-1, 1].
ACTION_BINS = 20


def action_entropy(policy: TanhNormal | TruncNormal, bins: int = ACTION_BINS) -> Tensor:
    """Entropy (nats) of each action dimension put into ``bins`` equal bins of [-1, 1]:
    ``[..., A]`` parameters → ``[..., A]``, in ``[0, ln bins]``.

    One number for both actor distributions, in action space. Their own entropies are not
    comparable: a clipped Normal has atoms at the bounds (its differential entropy is -∞),
    ``TruncNormal``'s bonus is the unclipped Normal's (unchanged however much mass the clip
    piles on a bound), and ``TanhNormal``'s is a one-sample estimate that falls without limit
    as actions pile up at ±1. Binned, both are exact (closed form from ``μ`` and ``σ``, which
    the actor's update already computes: no sampling, no extra forward pass), bounded, equal
    to ``ln bins`` for uniform random actions, and near 0 when every action lands in the bin
    next to a bound — the saturation this measures.
    """
    inner = torch.linspace(-1.0, 1.0, bins + 1, device=policy.mean.device)[1:-1]
    cdf = policy.action_cdf(inner)
    edge = cdf.new_zeros(*cdf.shape[:-1], 1)
    probs = torch.cat([edge, cdf, edge + 1.0], -1).diff(dim=-1).clamp(min=0.0)
    return -(probs * probs.clamp(min=1e-12).log()).sum(-1)


def saturated_share(policy: TanhNormal | TruncNormal, bound: float) -> Tensor:
    """``P(|a| > bound)`` of each action dimension, ``[..., A]`` (closed form, as
    :func:`action_entropy`)."""
    cdf = policy.action_cdf(torch.tensor([-bound, bound], device=policy.mean.device))
    return cdf[..., 0] + 1.0 - cdf[..., 1]


def normal_log_density(x: Tensor, mean: Tensor, std: Tensor) -> Tensor:
    """``log N(x; mean, std²)`` element-wise."""
    return -0.5 * ((x - mean) / std).square() - std.log() - 0.5 * math.log(2 * math.pi)


class TanhNormal:
    """A Normal over pre-squash actions ``u`` mapped to ``a = tanh(u)`` in (-1, 1).

    Args:
        mean: ``[..., A]`` mean of ``u``.
        std: ``[..., A]`` standard deviation of ``u`` (positive).
    """

    def __init__(self, mean: Tensor, std: Tensor):
        self.mean, self.std = mean, std

    def rsample(self) -> tuple[Tensor, Tensor]:
        """A reparameterised sample ``a`` and its log-density ``log π(a)`` ``([..., A], [...])``.

        The log-density includes the tanh Jacobian,
        ``log(1 - tanh(u)^2) = 2 * (log 2 - u - softplus(-2u))`` (numerically stable).
        """
        u = self.mean + self.std * torch.randn_like(self.mean)
        return torch.tanh(u), self._log_density(u)

    def _log_density(self, u: Tensor) -> Tensor:
        """``log π(tanh(u))`` of pre-squash values ``u [..., A]``: ``[...]``."""
        jacobian = 2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))
        return (normal_log_density(u, self.mean, self.std) - jacobian).sum(-1)

    def log_prob(self, action: Tensor) -> Tensor:
        """``log π(a)`` of actions ``a`` in (-1, 1) ``[..., A]`` → ``[...]`` (the tanh Jacobian
        included; ``a`` is clamped to ``±(1 - 1e-6)``, where ``atanh`` is finite)."""
        bound = 1.0 - 1e-6
        return self._log_density(torch.atanh(action.clamp(-bound, bound)))

    def mode(self) -> Tensor:
        """The squashed mean ``tanh(mean)`` ``[..., A]`` (the evaluation action)."""
        return torch.tanh(self.mean)

    def action_cdf(self, points: Tensor) -> Tensor:
        """``P(a ≤ x)`` at points ``x [P]`` inside (-1, 1): ``[..., A, P]``."""
        z = (torch.atanh(points) - self.mean[..., None]) / self.std[..., None]
        return torch.special.ndtr(z)


class TruncNormal:
    """URLB-pixels' actor distribution (``dist: trunc_normal``, DrQ-v2's ``TruncatedNormal``):
    a Normal whose mean lies in [-1, 1], its samples clipped to ``[-1 + EPS, 1 - EPS]`` with a
    straight-through gradient (the clipped sample's gradient is the unclipped one's).

    Its entropy is the Normal's, ``Σ ½ log(2πe σ²)``, as the reference's ``policy.entropy()``:
    bounded below by the std's floor, so some action noise always remains, however far the
    mean goes towards the bounds.

    Args:
        mean: ``[..., A]`` mean, in [-1, 1].
        std: ``[..., A]`` standard deviation (positive).
    """

    EPS = 1e-6

    def __init__(self, mean: Tensor, std: Tensor):
        self.mean, self.std = mean, std

    def entropy(self) -> Tensor:
        """The Normal's entropy, summed over actions: ``[...]``."""
        return (0.5 * math.log(2 * math.pi * math.e) + self.std.log()).sum(-1)

    def rsample(self) -> tuple[Tensor, Tensor]:
        """A clipped reparameterised sample ``[..., A]`` and minus the entropy ``[...]`` (the
        bonus reads the exact entropy, not a one-sample estimate)."""
        sample = self.mean + self.std * torch.randn_like(self.mean)
        clipped = sample.clamp(-1.0 + self.EPS, 1.0 - self.EPS)
        return sample + (clipped - sample).detach(), -self.entropy()

    def log_prob(self, action: Tensor) -> Tensor:
        """The Normal's log-density at actions ``[..., A]``, summed: ``[...]`` (the
        reference's ``TruncatedNormal.log_prob``, which reads the clipped action as a Normal
        sample)."""
        return normal_log_density(action, self.mean, self.std).sum(-1)

    def mode(self) -> Tensor:
        """The mean ``[..., A]`` (the evaluation action)."""
        return self.mean

    def action_cdf(self, points: Tensor) -> Tensor:
        """``P(a ≤ x)`` of the clipped action at points ``x [P]`` inside (-1, 1):
        ``[..., A, P]`` (the clipped mass sits at the bounds, outside every such point)."""
        return torch.special.ndtr((points - self.mean[..., None]) / self.std[..., None])
