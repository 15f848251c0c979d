# @package _global_
# Fig. 5a: K = 10 ensemble heads.
ablation_name: heads_10
agent:
  intrinsic:
    heads: 10
