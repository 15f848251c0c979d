"""The agent: ``make_agent(load_agent_config(...), action_dim, device)``."""

from seex.agent.agent import Agent, agent_names, make_agent
from seex.agent.config import (
                               AgentConfig,
                               BehaviorConfig,
                               IntrinsicConfig,
                               OptimConfig,
                               WorldModelConfig,
                               load_agent_config,
)

__all__ = ["Agent", "AgentConfig", "BehaviorConfig", "IntrinsicConfig", "OptimConfig",
           "WorldModelConfig", "agent_names", "load_agent_config", "make_agent"]
