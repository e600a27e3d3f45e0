# @package _global_
# experiment=modern (and modern_ln, modern_plus) with obs=pixels: the pixel conventions of DrQ-v2. 84x84
# frames, the last 3 agent observations stacked, the per-task action repeat of PlaNet/CURL/DrQ (task files:
# pixels.action_repeat; DrQ-v2 uses 2 everywhere: env.action_repeat=2), random shifts of 4 pixels, DrQ-v2's
# encoder (four 32-filter conv layers, a 50-unit LayerNorm trunk), 1024-1024 heads, lr 1e-4, tau 0.01,
# Gaussian noise 0.2, no batch norm; the batch stays 256.
env:
  size: 84
  stack_mode: agent
  action_repeat: ${pixels.action_repeat}
  frame_stack: 3
network:
  hidden_sizes: [1024, 1024]
  channels: [32, 32, 32, 32]
  strides: [2, 1, 1, 1]
  trunk_features: 50
  batch_norm: false
  final_init: 3.0e-3
buffer:
  transform:
    _target_: ddpg_trl.augment.RandomShift
    pad: 4
target_update:
  tau: 0.01
optim:
  actor:
    lr: 1.0e-4
  critic:
    lr: 1.0e-4
exploration:
  std: 0.2
