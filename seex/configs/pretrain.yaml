# seex pretrain: the schema (seex/run/config.py) + an agent + a preset, then command-line overrides.
defaults:
  - pretrain_schema
  - agent: seex
  - preset: paper
  - ablation: null
  - _self_
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none

hydra:
  run: {dir: .}
  sweep: {dir: ., subdir: .}
  output_subdir: null
  job: {chdir: false}
