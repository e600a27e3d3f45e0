# SLURM through Hydra's submitit launcher. Set partition/account for your cluster, e.g.
#   -m hydra/launcher=slurm hydra.launcher.partition=gpu resume=auto
# With resume=auto, a preempted or timed-out job writes a checkpoint on SLURM's USR2 warning, is
# requeued (up to max_num_timeout times) and continues where it stopped.
defaults:
  - submitit_slurm
cpus_per_task: ${ddpg_trl.job_threads:${threads}}  # threads=auto: one
timeout_min: 1440
signal_delay_s: 120
max_num_timeout: 20
