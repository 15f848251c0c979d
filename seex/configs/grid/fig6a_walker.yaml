# Fig. 6a (walker, 2M pre-training frames): SeeX and Plan2Explore without augmentation and
# with random shift in pre-training (pDA), fine-tuning (fDA) or both.
domain: walker
agents: [seex, plan2explore]
ablations: [none, pda, fda, pda_fda]
seeds: [0, 1, 2]
distractors: driving
preset: paper
pretrain_frames: 2000000
snapshots: [2000000]
finetune_from: [2000000]
finetune_frames: 100000
