# Collection in its own process, overlapped with learning (TorchRL's AsyncCollector). The worker steps a
# copy of the training env with a copy of the policy, whose weights the trainer sends every
# policy_sync_every updates. Not exactly resumable: a resumed run starts a new episode.
_target_: torchrl.collectors.AsyncCollector
_partial_: true
frames_per_batch: 10      # env steps per batch the worker hands over
total_frames: ${total_frames}
init_random_frames: ${init_random_frames}
device: ${device}
num_threads: ${ddpg_trl.explicit_threads:${threads}}  # the trainer's torch threads; auto (null): TorchRL leaves the worker a core
num_envs: 1               # envs the worker steps as one batch
policy_sync_every: 50     # updates between sending the policy's weights to the worker
weight_sync_schemes:
  policy:
    # The worker keeps its own copy of the weights and takes new ones only when the trainer sends them.
    _target_: torchrl.weight_update.SharedMemWeightSyncScheme
    atomic: true
