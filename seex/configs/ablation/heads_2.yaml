# @package _global_
# Fig. 5a: K = 2 ensemble heads.
ablation_name: heads_2
agent:
  intrinsic:
    heads: 2
