# @package _global_
# DIAYN (URLB-pixels variant): 50 one-hot skills resampled every 50 agent steps, discriminator
# MLP feat → 1224 → 1224 → 50; r = log q(z|s) − log(1/50); skill-conditioned actor/critic;
# actor entropy 0.1. Fine-tuning fixes the skill with the best mean reward after the seed frames.
agent:
  name: diayn
  intrinsic:
    layers: 2
    units: 1224
    skills: 50
    skill_every: 50
  behavior:
    actor_entropy: 0.1   # URLB-pixels' actor_ent (agent/diayn_dreamer.yaml)
