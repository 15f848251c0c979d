# Fig. 5c (walker): the Exo-Rec weight alpha in {0.5, 1, 2, 3, 5}.
domain: walker
agents: [seex]
ablations: [alpha_0.5, alpha_1, alpha_2, alpha_3, alpha_5]
seeds: [0, 1, 2]
distractors: driving
preset: paper
pretrain_frames: 500000
snapshots: [500000]
finetune_from: [500000]
finetune_frames: 100000
