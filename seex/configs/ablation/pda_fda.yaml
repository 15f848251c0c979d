# @package _global_
# Fig. 6a 'pDA+fDA': random shift in both phases.
ablation_name: pda_fda
augment:
  pretrain: true
  finetune: true
