# @package _global_
# Fig. 6a 'fDA': the same random shift in fine-tuning only.
ablation_name: fda
augment:
  finetune: true
