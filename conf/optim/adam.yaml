# Adam for both networks; weight decay 1e-2 on the critic only (paper), applied decoupled from Adam's moments
# (AdamW: w <- w - lr * 1e-2 * w each step). The paper does not give its form; as an L2 term through Adam it
# flattens the critic's action dependence and the policy never moves (docs/paper_preset.md).
final_lr_scale: 1.0       # rates fall linearly to this fraction by total_frames (1: constant, paper)
decay_biases_and_norms: false   # weight decay on weight matrices only, not on biases and batch-norm affine
actor:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-4
  weight_decay: 0.0
  fused: true             # one fused kernel per step: about 3x faster than the loop on CPU
critic:
  _target_: torch.optim.AdamW   # with weight_decay 0 (the modern presets) it is exactly Adam
  _partial_: true
  lr: 1.0e-3
  weight_decay: 1.0e-2
  fused: true
