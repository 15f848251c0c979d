# @package _global_
# Dreamer: one-branch world model, no intrinsic reward. Pre-trained with random actions
# (reward=none) unless reward=extrinsic is given (a supervised Dreamer on the pre-training task).
agent:
  name: dreamer
reward: none
# The actor's entropy weight is the default 1e-4, URLB-pixels' actor_ent (agent/dreamer.yaml).
