# collector=distributed on torch.distributed instead of Ray (TorchRL's DistributedCollector): workers started
# as local processes (launcher mp) or SLURM jobs (launcher submitit, with backend_options.slurm_kwargs), joined
# over TCP. TorchRL keeps no state for this collector: a resumed run starts new episodes.
_target_: torchrl.collectors.Collector
_partial_: true
_convert_: all            # backend_options reach TorchRL as plain dicts
backend: distributed
num_collectors: 2         # worker processes; the builder gives each its own env factory and seed
sync: true                # every batch holds frames_per_batch / num_collectors frames of each worker
frames_per_batch: 10      # frames per batch, all workers together
total_frames: ${total_frames}
init_random_frames: ${init_random_frames}
device: ${device}
backend_options:
  launcher: mp            # mp: processes on this machine; submitit: SLURM jobs
  backend: gloo           # torch.distributed's backend (nccl between GPUs)
num_envs: 1               # envs each worker steps as one batch
policy_sync_every: 50     # updates between sending the policy's weights to the workers
