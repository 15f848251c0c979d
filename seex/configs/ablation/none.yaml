# @package _global_
# The full method: no ablation (lets a sweep list it beside the ablations).
ablation_name: none
