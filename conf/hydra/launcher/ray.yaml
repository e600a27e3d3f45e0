# Ray through Hydra's Ray launcher (pip install -e ".[ray]"): each job is one Ray task.
# With address null the launcher starts Ray on this machine, with num_cpus cores; join a running cluster with
#   -m hydra/launcher=ray hydra.launcher.ray.init.address=auto
# Each task asks Ray for `threads` cores, so Ray runs as many jobs at once as the cores allow, as `local` does.
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: null
    num_cpus: ${ddpg_trl.cores:}
    include_dashboard: false
    _system_config:
      worker_niceness: 0  # Ray's default, 15, starves its workers whenever anything else runs
  remote:
    num_cpus: ${ddpg_trl.cores_per_job:${threads}}
    max_calls: 1  # a fresh worker process per job: no torch threads or env state carried between runs
