# @package _global_
# Plan2Explore (URLB-pixels variant): one-branch world model, disagreement on the next embedding.
agent:
  name: plan2explore
