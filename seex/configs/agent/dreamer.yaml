# @package _global_
# Dreamer: one-branch world model, no intrinsic reward. Pre-trained with random actions
# (reward=none) unless reward=extrinsic is given (a supervised Dreamer on the pre-training task).
agent:
  name: dreamer
  behavior:
    actor_entropy: 1.0e-4   # URLB-pixels' actor_ent (agent/dreamer.yaml)
reward: none
