# @package _global_
# Fig. 5c: Exo-Rec weight alpha = 1 (instead of the domain's value).
ablation_name: alpha_1
agent:
  world_model:
    exo_rec_scale: 1
