# The CPU study's toy_reach part (seex/configs/study/cpu_study.yaml runs it with distractors
# none and driving): SeeX, Plan2Explore and Dreamer (random actions in pre-training), 3 seeds,
# 1000 pre-training updates (1000 seed frames, then one update per 10 frames) and 150
# fine-tuning updates, each on one torch thread. Sizes: docs/results.md ("How the sizes were
# chosen").
domain: toy
agents: [seex, plan2explore, dreamer]
seeds: [0, 1, 2]
distractors: driving
preset: small
pretrain_frames: 11000
snapshots: [11000]
finetune_from: [11000]
tasks: [toy_reach]
finetune_frames: 2500
extra: [train.seed_frames=1000, train.train_every=10, train.eval_every=2500,
        train.media_every=11000, train.log_every=500, logger.progress=false,
        logger.tensorboard=false]
