# One GPU per job on a SLURM cluster (a 2M-frame pre-training run is ~80 GPU-hours on an
# RTX 3090 in the paper: ask for the time your partition allows; preempted or timed-out jobs are
# requeued by submitit and resume from their run directory). Set the partition yourself:
#   hydra/launcher=slurm_gpu hydra.launcher.partition=<name>
defaults:
  - submitit_slurm

timeout_min: 2880
gpus_per_node: 1
tasks_per_node: 1
cpus_per_task: 8
mem_gb: 32
max_num_timeout: 30
signal_delay_s: 300
