# @package _global_
# Fig. 5b: actor and critic read [s+, s-] (s- imagined with its own action-free prior).
ablation_name: both_branch
agent:
  policy_input: both
