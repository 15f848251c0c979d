# @package _global_
# Fig. 5a 'w/o Exo-Rec': alpha = 0 (the exogenous decoder's own reconstruction term is dropped).
ablation_name: no_exo_rec
agent:
  world_model:
    exo_rec_scale: 0.0
