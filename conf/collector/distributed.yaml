# Collection spread over num_collectors worker processes, on this machine or a Ray cluster, through TorchRL's
# Collector on its ray backend (pip install -e ".[ray]"; a local Ray unless backend_options.ray_init_config.address
# names a cluster). collector=distributed_torch does the same over torch.distributed.
# Each worker steps its own copy of the training env (seeds seed, seed + num_envs, ...) with its own copy of
# the policy, whose weights the trainer sends every policy_sync_every updates. Not exactly resumable: a
# resumed run starts new episodes.
_target_: torchrl.collectors.Collector
_partial_: true
_convert_: all            # backend_options reach Ray as plain dicts
backend: ray
num_collectors: 2         # worker processes; the builder gives each its own env factory and seed
sync: true                # every batch holds frames_per_batch / num_collectors frames of each worker
frames_per_batch: 10      # frames per batch, all workers together
total_frames: ${total_frames}
init_random_frames: ${init_random_frames}
device: ${device}
backend_options:
  ray_init_config:
    address: null         # null: start Ray here; "auto" or "ray://HOST:10001" joins a cluster
    num_cpus: ${ddpg_trl.cores:}
    include_dashboard: false
    _system_config:
      worker_niceness: 0  # Ray's default, 15, starves its workers whenever anything else runs
    log_to_driver: false
  remote_configs:
    num_cpus: 1
    memory: 1073741824    # bytes Ray reserves per worker
num_envs: 1               # envs each worker steps as one batch
policy_sync_every: 50     # updates between sending the policy's weights to the workers
