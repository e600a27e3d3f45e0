# TorchRL's Collector, in the training process.
_target_: torchrl.collectors.Collector
_partial_: true
frames_per_batch: 10      # env steps per collector iteration; updates follow each batch (utd_ratio)
total_frames: ${total_frames}
init_random_frames: ${init_random_frames}
device: ${device}
