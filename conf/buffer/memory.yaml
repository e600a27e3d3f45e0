# Uniform replay over a preallocated in-memory storage.
_target_: torchrl.data.TensorDictReplayBuffer
storage:
  _target_: torchrl.data.LazyTensorStorage
  max_size: 1_000_000
  device: ${device}
sampler:
  _target_: torchrl.data.RandomSampler
batch_size: 64
