# @package _global_
# SeeX: separated world model (endo s+ / exo s-), disagreement of K heads on the next endo embedding.
agent:
  name: seex
  behavior:
    actor_entropy: 0.0   # URLB-pixels' actor_ent (Plan2Explore's: agent/plan2explore.yaml)
