# Pixel replay that stores each rendered frame once, as uint8, and rebuilds the stacks when sampling
# (ddpg_trl/frame_storage.py), on memory-mapped files in the run directory: the paper's 1e6 pixel
# transitions do not fit in RAM (about 13 GB in the agent stacking mode, 38 GB in the paper's).
_target_: torchrl.data.TensorDictReplayBuffer
storage:
  _target_: ddpg_trl.frame_storage.FrameStackMemmapStorage
  max_size: 1_000_000
  scratch_dir: ${run_dir}/replay_buffer
  frame_stack: ${env.frame_stack}
  stack_mode: ${env.stack_mode}
  existsok: true          # a resumed run refills these files from its replay journal (run_dir/replay)
sampler:
  _target_: ddpg_trl.frame_storage.FrameStackSampler
batch_size: 16
transform: null          # a transform of sampled batches, e.g. ddpg_trl.augment.RandomShift
