"""The agent: ``make_agent(load_agent_config(...), action_dim, device)``.

Importing this package (or :mod:`seex.agent.config`) does not import torch; ``make_agent`` and
``Agent`` import the networks when first used.
"""

from seex.agent.config import (
    AgentConfig,
    BehaviorConfig,
    IntrinsicConfig,
    OptimConfig,
    WorldModelConfig,
    load_agent_config,
)
from seex.intrinsic.registry import method_names as agent_names
from seex.lazy import exports

__getattr__, __dir__ = exports(__name__, "seex.agent.agent:Agent", "seex.agent.agent:make_agent")

__all__ = ["Agent", "AgentConfig", "BehaviorConfig", "IntrinsicConfig", "OptimConfig",  # noqa: F822
           "WorldModelConfig", "agent_names", "load_agent_config", "make_agent"]
