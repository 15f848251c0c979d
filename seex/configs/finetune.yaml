# seex finetune: the schema + a preset (by default the pre-training run's); the agent comes from the snapshot.
defaults:
  - finetune_schema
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
