# Uniform replay over memory-mapped files in the run directory (buffers larger than RAM).
_target_: torchrl.data.TensorDictReplayBuffer
storage:
  _target_: torchrl.data.LazyMemmapStorage
  max_size: 1_000_000
  scratch_dir: ${run_dir}/replay_buffer
  existsok: true          # a resumed run refills these files from its replay journal (run_dir/replay)
  device: cpu
sampler:
  _target_: torchrl.data.RandomSampler
batch_size: 64
