# SeeX and Plan2Explore on distracted walker (driving) at the CPU study's scale, 2 seeds, 800
# pre-training updates (2000 seed frames, then one update per 5 frames) and fine-tuning on
# walker_walk, fast rendering, each run on one torch thread. Not a part of seex study (it does
# not fit the study's time: docs/results.md); run it with seex sweep run grid=cpu_study_walker.
domain: walker
agents: [seex, plan2explore]
seeds: [0, 1]
distractors: driving
preset: small
pretrain_frames: 6000
snapshots: [6000]
finetune_from: [6000]
tasks: [walker_walk]
finetune_frames: 3000
extra: [render=fast, train.seed_frames=2000, train.train_every=5, train.eval_every=3000,
        train.media_every=3000, logger.progress=false, logger.tensorboard=false]
