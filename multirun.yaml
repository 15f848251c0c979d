hydra:
  run:
    dir: .
  sweep:
    dir: .
    subdir: .
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    root: null
    disable_existing_loggers: false
  job_logging:
    version: 1
    root: null
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks: {}
  output_subdir: null
  overrides:
    hydra:
    - hydra.mode=MULTIRUN
    task:
    - preset=debug
    - snapshot=/tmp/pytest-of-root/pytest-18/protocol0/pt/snapshots/snapshot_400.pt
    - task=toy_reach
    - frames=100
    - train.eval_episodes=1
    - agent.optim.actor_lr=8e-05,0.002
    - run_dir=/tmp/pytest-of-root/pytest-18/test_each_job_of_a_finetune_sw0/lr${agent.optim.actor_lr}
    - logger.progress=false
    - logger.tensorboard=false
  job:
    name: hydra_app
    chdir: false
    override_dirname: agent.optim.actor_lr=8e-05,0.002,frames=100,logger.progress=false,logger.tensorboard=false,preset=debug,run_dir=/tmp/pytest-of-root/pytest-18/test_each_job_of_a_finetune_sw0/lr${agent.optim.actor_lr},snapshot=/tmp/pytest-of-root/pytest-18/protocol0/pt/snapshots/snapshot_400.pt,task=toy_reach,train.eval_episodes=1
    id: ???
    num: ???
    config_name: finetune
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/wt-structure
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/wt-structure/seex/configs
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      ablation: null
      preset: debug
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: none
      hydra/hydra_logging: none
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
seed: -1
device: auto
render: paper
envs: 1
preset_name: debug
ablation_name: none
debug: false
train:
  seed_frames: 200
  train_every: 10
  log_every: 100
  checkpoint_every: 400
  eval_every: 300
  eval_episodes: 1
  eval_top_k: 0
  media_every: 500
  max_episode_frames: 0
augment:
  pretrain: false
  finetune: false
  pad: 4
  copies: 1
logger:
  tensorboard: false
  wandb: false
  progress: false
snapshot: /tmp/pytest-of-root/pytest-18/protocol0/pt/snapshots/snapshot_400.pt
task: toy_reach
distractors: ''
frames: 100
transfer_critic: false
run_dir: /tmp/pytest-of-root/pytest-18/test_each_job_of_a_finetune_sw0/lr${agent.optim.actor_lr}
agent:
  name: seex
  domain: walker
  precision: fp32
  channels_last: false
  batch_size: 2
  batch_length: 8
  policy_input: endo
  world_model:
    encoder_depth: 4
    decoder_depth: 4
    deter: 16
    hidden: 16
    stoch: 4
    classes: 4
    unimix: 0.0
    kl_balance: 0.8
    kl_free: 1.0
    endo_kl_scale: 1.0
    exo_kl_scale: 1.0
    exo_rec_scale: null
    separation_delay: 0
    separation_ramp: 0
    kl_delay: null
    kl_ramp: null
    mask_squash: sigmoid
    image_scale: 1.0
    inverse_scale: 0.0
    zero_actions: false
    endo_kl_free: null
    exo_kl_free: null
    endo_rec_scale: 0.0
    mask_action_scale: 0.0
    mask_action_steps: 3
    mask_action_temperature: 0.02
    mask_action_gate: 0.5
    exo_adversary_scale: 0.0
    reward_scale: 1.0
    reward_layers: 1
    reward_units: 16
  behavior:
    horizon: 4
    discount: 0.99
    return_lambda: 0.95
    actor_layers: 1
    actor_units: 16
    critic_layers: 1
    critic_units: 16
    actor_entropy: 0.0001
    actor_min_std: 0.1
    target_every: 100
  intrinsic:
    heads: 5
    target: embedding
    layers: 1
    units: 16
    scale: 1.0
    normalize: true
    momentum: 0.95
    outputs: 512
    knn_k: 12
    knn_rms: true
    knn_clip: 0.0
    knn_memory_mb: 256
    skills: 50
    skill_every: 50
  optim:
    world_model_lr: 0.0003
    actor_lr: 8.0e-05
    critic_lr: 8.0e-05
    intrinsic_lr: 0.0003
    eps: 1.0e-05
    clip: 100.0
    weight_decay: 1.0e-06
