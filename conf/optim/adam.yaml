# Adam for both networks; L2 weight decay on the critic only (paper).
final_lr_scale: 1.0       # rates fall linearly to this fraction by total_frames (1: constant, paper)
decay_biases_and_norms: false   # weight decay on weight matrices only, not on biases and batch-norm affine
actor:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-4
  weight_decay: 0.0
  fused: true             # one fused kernel per step: about 3x faster than the loop on CPU
critic:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-3
  weight_decay: 1.0e-2
  fused: true
