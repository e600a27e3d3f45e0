# @package _global_
# TD3 with the TD3 paper's settings (Fujimoto et al., 2018): 400-300 networks without normalization, the
# action entering the critic at its input, Adam at 1e-3 for both networks, batch 100, tau 0.005, Gaussian
# exploration noise 0.1, target noise 0.2 clipped at 0.5, the actor stepping every second update, and
# 10,000 uniform random steps before learning.
defaults:
  - override /loss: td3
  - override /exploration: gaussian
init_random_frames: 10_000
network:
  hidden_sizes: [400, 300]
  batch_norm: false
  critic_action_layer: 0
buffer:
  batch_size: 100
target_update:
  tau: 0.005
optim:
  actor:
    lr: 1.0e-3
  critic:
    lr: 1.0e-3
    weight_decay: 0.0
exploration:
  std: 0.1
