# Prioritized replay (Schaul et al., 2016, proportional): TorchRL's PrioritizedSampler over an in-memory storage.
# Each transition is drawn with probability ~ (|TD error| + eps) ** alpha; the losses weight its error by the
# importance weight (N P(i)) ** -beta / max, with beta annealed from beta to beta_end over the run's frames.
# The learner writes each sampled transition's |TD error| under "td_error" and the loop writes it back as
# its priority after every update (docs/configuration.md).
_target_: torchrl.data.TensorDictReplayBuffer
storage:
  _target_: torchrl.data.LazyTensorStorage
  max_size: 1_000_000
  device: ${device}
sampler:
  _target_: ddpg_trl.prioritized.AnnealedPrioritizedSampler
  max_capacity: ${..storage.max_size}
  alpha: 0.6
  beta: 0.4                # at the first frame
  beta_end: 1.0            # at annealing_frames and after
  annealing_frames: ${total_frames}
  eps: 1.0e-6
priority_key: td_error
batch_size: 64
