"""The recurrent state-space model (DreamerV2 style), one class for both SeeX branches.

Prior (transition):  ``h_t = GRU(h_{t-1}, [s_{t-1}, a_{t-1}])``, ``s_t ~ p(s_t | h_t)``.
Posterior:           ``s_t ~ q(s_t | h_t, e_t)`` with ``e_t`` the encoder embedding of ``o_t``.

The stochastic state is ``S`` categoricals of ``C`` classes sampled with straight-through
gradients. With ``action_size = 0`` the transition has no action input at all, which is the
exogenous branch of SeeX: ``q(s⁻_t | s⁻_{t-1})`` (paper §4.1, Def. 2.1).

The KL term (:func:`kl_loss`) uses KL balancing (0.8 on the prior side) and free nats applied
to the batch mean, as in DreamerV2 (``free_avg``).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn

from seex.nets.distributions import categorical_kl, categorical_logits, sample_one_hot
from seex.types import State, check_shape


class LayerNormGRU(nn.Module):
    """GRU cell with LayerNorm on the gates and an update bias of -1 (DreamerV2).

    The gates' linear layer has a bias before the LayerNorm, as in DreamerV2 and URLB-pixels
    (``GRUCell``: ``bias=norm is not None``): a LayerNorm removes the mean of a bias over the
    gates, not the bias.

    Args:
        inputs: input size.
        size: state size ``D``.
    """

    def __init__(self, inputs: int, size: int):
        super().__init__()
        self.linear = nn.Linear(inputs + size, 3 * size)
        self.norm = nn.LayerNorm(3 * size)
        self.size = size

    def forward(self, x: Tensor, state: Tensor) -> Tensor:
        """One step: input ``[..., inputs]`` and state ``[..., D]`` → new state ``[..., D]``."""
        parts = self.norm(self.linear(torch.cat([x, state], -1)))
        reset, candidate, update = parts.split(self.size, -1)
        candidate = torch.tanh(torch.sigmoid(reset) * candidate)
        update = torch.sigmoid(update - 1.0)
        return (update * candidate + (1.0 - update) * state).float()


class RSSM(nn.Module):
    """Recurrent state-space model with a discrete stochastic state.

    Args:
        embed_size: encoder embedding size ``E``.
        action_size: action size ``A``; 0 gives an action-free transition.
        deter: GRU state size ``D``.
        hidden: width of the hidden layers around the GRU.
        stoch: number of categorical variables ``S``.
        classes: classes per variable ``C``.
        unimix: uniform mixture weight of the categoricals (0 = off).
        zero_actions: replace every action by zeros (the zero-action control): the transition
            keeps its action input, but nothing of the actions reaches it.
    """

    def __init__(self, embed_size: int, action_size: int, deter: int, hidden: int,
                 stoch: int, classes: int, unimix: float = 0.0, zero_actions: bool = False):
        super().__init__()
        self.embed_size, self.action_size = embed_size, action_size
        self.zero_actions = zero_actions
        self.deter, self.stoch, self.classes, self.unimix = deter, stoch, classes, unimix
        self.feat_size = deter + stoch * classes
        self.transition_in = nn.Sequential(nn.Linear(stoch * classes + action_size, hidden),
                                           nn.ELU())
        self.gru = LayerNormGRU(hidden, deter)
        self.prior_head = nn.Sequential(nn.Linear(deter, hidden), nn.ELU(),
                                        nn.Linear(hidden, stoch * classes))
        self.post_head = nn.Sequential(nn.Linear(deter + embed_size, hidden), nn.ELU(),
                                       nn.Linear(hidden, stoch * classes))

    def initial(self, batch: int, device: torch.device | str) -> State:
        """The all-zeros start state ``[batch]``."""
        zeros = torch.zeros(batch, self.stoch, self.classes, device=device)
        return State(deter=torch.zeros(batch, self.deter, device=device), stoch=zeros,
                     logits=zeros.clone())

    def _stochastic(self, deter: Tensor, head: nn.Module, x: Tensor,
                    uniform: Tensor | None = None) -> State:
        logits = head(x).reshape(*x.shape[:-1], self.stoch, self.classes)
        logits = categorical_logits(logits.float(), self.unimix)
        return State(deter=deter, stoch=sample_one_hot(logits, uniform), logits=logits)

    def img_step(self, prev: State, action: Tensor | None,
                 uniform: Tensor | None = None) -> State:
        """Prior step ``p(s_t | s_{t-1}, a_{t-1})``: ``[...]`` state and ``[..., A]`` → ``[...]``.

        ``action`` must be ``None`` (or have size 0) for an action-free RSSM. ``uniform``: the
        sampling noise ``[..., S, C]`` in [0, 1) (default: fresh), e.g. to roll two action
        sequences with the same noise.
        """
        deter = self._transition(prev, action)
        return self._stochastic(deter, self.prior_head, deter, uniform)

    def _transition(self, prev: State, action: Tensor | None) -> Tensor:
        """The deterministic part of the prior step: ``h_t`` ``[..., D]``."""
        x = prev.stoch.flatten(-2)
        if self.action_size:
            if action is None:
                raise ValueError(f"RSSM with action_size={self.action_size} needs an action")
            check_shape("action", action, (*prev.batch_shape, self.action_size))
            if self.zero_actions:
                action = torch.zeros_like(action)
            x = torch.cat([x, action.to(x.dtype)], -1)
        elif action is not None and action.shape[-1] != 0:
            raise ValueError("action-free RSSM (action_size=0) got an action of shape "
                             f"{tuple(action.shape)}")
        return self.gru(self.transition_in(x), prev.deter)

    def obs_step(self, prior: State, embed: Tensor) -> State:
        """Posterior ``q(s_t | h_t, e_t)`` from the prior's deter and the embedding ``[..., E]``."""
        return self._stochastic(prior.deter, self.post_head,
                                self._posterior_input(prior.deter, embed))

    @staticmethod
    def _posterior_input(deter: Tensor, embed: Tensor) -> Tensor:
        return torch.cat([deter, embed.to(deter.dtype)], -1)

    def observe(self, embed: Tensor, action: Tensor | None, is_first: Tensor,
                start: State | None = None) -> tuple[State, State]:
        """Filter a sequence: posteriors and priors ``[B, T]``.

        Args:
            embed: ``[B, T, E]`` embeddings of ``o_t``.
            action: ``[B, T, A]`` with ``action[:, t] = a_{t-1}`` (``None`` if action-free).
            is_first: ``[B, T]`` bool; the state is reset to :meth:`initial` where true.
            start: state ``[B]`` before step 0 (default: the initial state).

        Returns:
            ``(post, prior)``, each a :class:`State` with leading dims ``[B, T]``.
        """
        batch, length = embed.shape[:2]
        check_shape("embed", embed, (batch, length, self.embed_size))
        check_shape("is_first", is_first, (batch, length))
        if action is not None and self.action_size:
            check_shape("action", action, (batch, length, self.action_size))
        prev = start if start is not None else self.initial(batch, embed.device)
        posts, noise = [], []
        shape = (batch, self.stoch, self.classes)
        for t in range(length):
            prev = self.reset(prev, is_first[:, t])
            step_action = action[:, t] if self.action_size else None
            deter = self._transition(prev, step_action)
            # the prior's noise is drawn here, before the posterior's, as a step-by-step
            # img_step + obs_step would: the same random stream
            noise.append(torch.rand(shape, device=embed.device))
            x = self._posterior_input(deter, embed[:, t])
            prev = self._stochastic(deter, self.post_head, x)
            posts.append(prev)
        post = State.stack(posts, 1)
        # the prior head once for all steps (only the posterior's sample feeds the next step)
        prior = self._stochastic(post.deter, self.prior_head, post.deter, torch.stack(noise, 1))
        return post, prior

    @staticmethod
    def reset(state: State, is_first: Tensor) -> State:
        """Zero (= the initial state) the entries ``[B]`` that start an episode."""
        keep = (~is_first).to(state.deter.dtype)
        return State(deter=state.deter * keep[:, None], stoch=state.stoch * keep[:, None, None],
                     logits=state.logits * keep[:, None, None])

    def imagine(self, start: State, horizon: int,
                policy: Callable[[State], Tensor] | None = None) -> tuple[State, Tensor | None]:
        """Roll the prior forward ``horizon`` steps from ``start`` ``[N]``.

        Args:
            start: states ``[N]``.
            horizon: number of steps ``H``.
            policy: maps a state ``[N]`` to an action ``[N, A]`` (required unless action-free);
                gradients flow through the dynamics to the policy.

        Returns:
            ``(states [N, H + 1], actions [N, H, A] or None)``; index 0 of the states is
            ``start``.
        """
        if self.action_size and policy is None:
            raise ValueError("imagining with an action-conditioned RSSM needs a policy")
        states, actions = [start], []
        for _ in range(horizon):
            action = policy(states[-1]) if self.action_size else None
            states.append(self.img_step(states[-1], action))
            if action is not None:
                actions.append(action)
        stacked = State.stack(states, 1)
        return stacked, torch.stack(actions, 1) if actions else None


def kl_loss(post_logits: Tensor, prior_logits: Tensor, balance: float = 0.8,
            free: float = 1.0) -> tuple[Tensor, Tensor]:
    """KL balancing with free nats on the mean (DreamerV2, ``free_avg=True``).

    ``loss = balance * max(mean KL(sg(post) ‖ prior), free)
    + (1 - balance) * max(mean KL(post ‖ sg(prior)), free)``: the prior is pulled towards the
    posterior faster than the posterior towards the prior.

    Args:
        post_logits: ``[..., S, C]`` posterior logits.
        prior_logits: ``[..., S, C]`` prior logits.
        balance: weight of the prior-training side.
        free: free nats; each side is clamped from below after averaging over the batch.

    Returns:
        ``(loss, value)``: the scalar loss and the mean KL(post ‖ prior) (for logging).
    """
    check_shape("prior logits", prior_logits, tuple(post_logits.shape))
    prior_side = categorical_kl(post_logits.detach(), prior_logits).mean()
    post_side = categorical_kl(post_logits, prior_logits.detach()).mean()
    loss = balance * prior_side.clamp(min=free) + (1.0 - balance) * post_side.clamp(min=free)
    return loss, prior_side.detach()
