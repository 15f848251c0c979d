# @package _global_
# Fig. 6a 'pDA': random shift (4-pixel replicate padding) on the world model's images in pre-training.
ablation_name: pda
augment:
  pretrain: true
