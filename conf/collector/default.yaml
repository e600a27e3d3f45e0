# TorchRL's Collector, in the training process, with its current step in its state_dict (exact resume).
# Any TorchRL collector fits here (e.g. torchrl.collectors.Collector itself: a resume then starts a new episode).
_target_: ddpg_trl.collector.ResumableCollector
_partial_: true
frames_per_batch: 10      # frames per collector iteration; updates follow each batch (utd_ratio)
total_frames: ${total_frames}
init_random_frames: ${init_random_frames}
device: ${device}
compile_policy: ${ddpg_trl.compiled:${compile},${total_frames},${init_random_frames}}  # torch.compile the acting policy (the top-level compile key)
num_envs: 1               # envs stepped as one batch (a SerialEnv); frames_per_batch counts all of their steps
policy_sync_every: 0      # updates between sending the policy's weights to the collector (0: never; in-process it acts with the trainer's)
