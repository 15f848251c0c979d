# @package _global_
# small: CPU-friendly sizes (see the README's separation and speed figures).
agent:
  precision: fp32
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
  behavior:
    actor_layers: 2
    actor_units: 128
    critic_layers: 2
    critic_units: 128
  intrinsic:
    units: 256
  optim:
    world_model_lr: 1.0e-3
