"""Behaviour learning in imagination: the actor-critic and its returns."""

from seex.behavior.actor_critic import Actor, ActorCritic
from seex.behavior.returns import StreamNorm, discount_weights, lambda_returns

__all__ = ["Actor", "ActorCritic", "StreamNorm", "discount_weights", "lambda_returns"]
