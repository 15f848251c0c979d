"""Behaviour learning in imagination: the actor-critic and its returns (imported on first use;
:mod:`seex.behavior.config` is light)."""

from seex.lazy import exports

__getattr__, __dir__ = exports(
    __name__, "seex.behavior.actor_critic:Actor", "seex.behavior.actor_critic:ActorCritic",
    "seex.behavior.returns:StreamNorm", "seex.behavior.returns:discount_weights",
    "seex.behavior.returns:lambda_returns", "seex.behavior.returns:state_rewards")

__all__ = ["Actor", "ActorCritic", "StreamNorm", "discount_weights", "lambda_returns",
           "state_rewards"]  # noqa: F822
