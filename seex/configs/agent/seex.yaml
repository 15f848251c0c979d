# @package _global_
# SeeX: separated world model (endo s+ / exo s-), disagreement of K heads on the next endo embedding.
agent:
  name: seex
