# The tests' grid: 2 agents x 1 seed on toy_reach at the debug preset, seconds per run.
domain: toy
agents: [seex, plan2explore]
seeds: [0]
distractors: none
preset: debug
pretrain_frames: 600
snapshots: [600]
finetune_from: [600]
finetune_frames: 300
extra: [logger.progress=false, logger.tensorboard=false]
