# @package _global_
# Fig. 5c: Exo-Rec weight alpha = 5 (instead of the domain's value).
ablation_name: alpha_5
agent:
  world_model:
    exo_rec_scale: 5
