# Claim 1 on toy_explore (docs/results.md): SeeX against Plan2Explore at the CPU study's sizes,
# five seeds per arm, both with DreamerV3's actor objective (REINFORCE, return normalisation,
# entropy weight 3e-4), the one with which Plan2Explore passes the sanity stage on toy_explore
# (docs/parity.md); each fine-tuned on toy_explore's goal for 150 updates as the CPU study's
# toy_reach runs. seex/configs/study/explore_study.yaml runs it without and with distractors.
domain: toy
pretrain_task: toy_explore
agents: [seex, plan2explore]
seeds: [0, 1, 2, 3, 4]
distractors: driving
preset: small
pretrain_frames: 11000
snapshots: [11000]
finetune_from: [11000]
finetune_frames: 2500
extra: [agent.behavior.actor_grad=reinforce, agent.behavior.return_norm=true,
        agent.behavior.actor_entropy=3e-4, train.seed_frames=1000, train.train_every=10,
        train.eval_every=2500, train.media_every=11000, train.log_every=250,
        logger.progress=false, logger.tensorboard=false]
