# A grid that runs on a laptop: SeeX vs Plan2Explore, 2 seeds, small preset, fast rendering.
domain: walker
agents: [seex, plan2explore]
seeds: [0, 1]
distractors: driving
preset: small
pretrain_frames: 50000
snapshots: [50000]
finetune_from: [50000]
tasks: [walker_stand, walker_walk]
finetune_frames: 20000
extra: [render=fast]
