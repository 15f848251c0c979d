# CPU-only SLURM jobs (debug/small presets). Set the partition yourself:
#   seex sweep run grid=<name> launcher=slurm_cpu partition=<name> [timeout_min=...]
defaults:
  - submitit_slurm

timeout_min: 240         # 4 h per job
cpus_per_task: 4
mem_gb: 16
max_num_timeout: 10      # submitit requeues a job that reached its time limit up to 10 times
signal_delay_s: 120
additional_parameters:
  requeue: true          # SLURM may requeue the job (preemption, scontrol requeue)
