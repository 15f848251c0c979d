# One GPU per job on a SLURM cluster (a 2M-frame pre-training run is ~80 GPU-hours on an
# RTX 3090 in the paper: ask for the time your partition allows; preempted or timed-out jobs are
# requeued and resume from their run directory). Set the partition yourself:
#   seex sweep run grid=<name> launcher=slurm_gpu partition=<name> [timeout_min=...]
#   seex pretrain -m ... hydra/launcher=slurm_gpu hydra.launcher.partition=<name>
defaults:
  - submitit_slurm

timeout_min: 2880        # 48 h per job
gpus_per_node: 1
tasks_per_node: 1
cpus_per_task: 8
mem_gb: 32
max_num_timeout: 30      # submitit requeues a job that reached its time limit up to 30 times
signal_delay_s: 300      # submitit's signal (SIGUSR2) 5 minutes before the limit: checkpoint
additional_parameters:
  requeue: true          # SLURM may requeue the job (preemption, scontrol requeue)
