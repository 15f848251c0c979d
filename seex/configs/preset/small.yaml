# @package _global_
# small: CPU-friendly sizes (see the README's separation and speed figures).
agent:                    # precision: auto (the default): bf16 where native, else fp32
  batch_size: 8
  batch_length: 32
  world_model:
    encoder_depth: 16
    decoder_depth: 16
    deter: 128
    hidden: 128
    stoch: 16
    classes: 16
    reward_layers: 2
    reward_units: 128
    separation_delay: 200   # SeeX: Exo-Rec off for 200 updates, then ramped in over 200
    separation_ramp: 200    # (from update 0 the exo branch takes the whole image: measured)
  behavior:
    actor_layers: 2
    actor_units: 128
    critic_layers: 2
    critic_units: 128
  intrinsic:
    units: 256
  optim:
    world_model_lr: 1.0e-3
preset_name: small
train:
  seed_frames: 2000
  train_every: 20
  log_every: 1000
  checkpoint_every: 10000
  eval_every: 10000
  eval_episodes: 5
  media_every: 5000
