# @package _global_
# Not a paper ablation: the information bottleneck of App. B eq. 12 with beta = 30 on the
# exogenous KL only (README "Separation"). It makes the exo branch drop what it cannot predict
# without actions, so the mask takes the moving objects (measured on toy_reach: both discs).
ablation_name: exo_bottleneck
agent:
  world_model:
    exo_kl_scale: 30.0
