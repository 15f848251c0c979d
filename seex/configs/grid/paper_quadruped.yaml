# Fig. 3 / Figs. 11-14 (quadruped): every method, 3 seeds, 2M pre-training frames with the four
# snapshots, each fine-tuned for 100k frames on the four quadruped tasks.
domain: quadruped
agents: [seex, plan2explore, icm, rnd, lbs, apt, diayn, aps, dreamer]
seeds: [0, 1, 2]
distractors: driving
preset: paper
pretrain_frames: 2000000
snapshots: [100000, 500000, 1000000, 2000000]
finetune_from: [100000, 500000, 1000000, 2000000]
finetune_frames: 100000
