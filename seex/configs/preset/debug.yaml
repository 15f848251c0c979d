# @package _global_
# debug: tiny sizes, seconds per update on a CPU (used by the tests).
agent:
  precision: fp32           # not auto: the tests compute the same numbers on every machine
  batch_size: 2
  batch_length: 8
  world_model:
    encoder_depth: 4
    decoder_depth: 4
    deter: 16
    hidden: 16
    stoch: 4
    classes: 4
    reward_layers: 1
    reward_units: 16
  behavior:
    horizon: 4
    actor_layers: 1
    actor_units: 16
    critic_layers: 1
    critic_units: 16
  intrinsic:
    units: 16
preset_name: debug
train:
  seed_frames: 200
  train_every: 10
  log_every: 100
  checkpoint_every: 400
  eval_every: 300
  eval_episodes: 2
  media_every: 500
