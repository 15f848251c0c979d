# @package _global_
# Plan2Explore (URLB-pixels variant): one-branch world model, disagreement on the next embedding.
agent:
  name: plan2explore
  behavior:
    actor_entropy: 0.0   # URLB-pixels' actor_ent (agent/plan2explore.yaml)
