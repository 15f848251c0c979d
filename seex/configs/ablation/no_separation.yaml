# @package _global_
# Fig. 5a 'w/o separation': one-branch world model, SeeX's disagreement reward on its full latent (same computation as URLB-pixels Plan2Explore).
ablation_name: no_separation
agent:
  name: plan2explore
