# CPU-only SLURM jobs (debug/small presets). Set the partition: hydra.launcher.partition=<name>
defaults:
  - submitit_slurm

timeout_min: 240
cpus_per_task: 4
mem_gb: 16
max_num_timeout: 10
