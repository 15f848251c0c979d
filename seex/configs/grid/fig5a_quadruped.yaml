# Fig. 5a (quadruped, 500k pre-training frames): full SeeX against w/o separation, w/o Exo-Rec,
# K = 2 and K = 10, fine-tuned on the four quadruped tasks.
domain: quadruped
agents: [seex]
ablations: [none, no_separation, no_exo_rec, heads_2, heads_10]
seeds: [0, 1, 2]
distractors: driving
preset: paper
pretrain_frames: 500000
snapshots: [500000]
finetune_from: [500000]
finetune_frames: 100000
