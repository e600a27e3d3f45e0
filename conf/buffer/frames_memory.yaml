# The frame-once pixel replay in memory (buffer=frames_memory), for buffers that fit in RAM.
_target_: torchrl.data.TensorDictReplayBuffer
storage:
  _target_: ddpg_trl.frame_storage.FrameStackStorage
  max_size: 1_000_000
  frame_stack: ${env.frame_stack}
  stack_mode: ${env.stack_mode}
  device: cpu
sampler:
  _target_: ddpg_trl.frame_storage.FrameStackSampler
batch_size: 16
transform: null          # a transform of sampled batches, e.g. ddpg_trl.augment.RandomShift
