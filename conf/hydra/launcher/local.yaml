# Local sweeps (the default for -m): Hydra's joblib launcher, one process per job, as many jobs at once
# as the CPU cores allow with `threads` torch threads each, so parallel jobs never oversubscribe.
defaults:
  - joblib
n_jobs: ${ddpg_trl.parallel_jobs:${threads}}
