# Fig. 5b (walker): the policy on s+ only (SeeX) against the both-branch policy pi(s+, s-).
domain: walker
agents: [seex]
ablations: [none, both_branch]
seeds: [0, 1, 2]
distractors: driving
preset: paper
pretrain_frames: 500000
snapshots: [500000]
finetune_from: [500000]
finetune_frames: 100000
