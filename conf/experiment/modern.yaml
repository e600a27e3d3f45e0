# @package _global_
# The setting of CleanRL, SB3 and TorchRL's DDPG example: 256-256 networks, no batch norm, batch 256,
# tau 0.005, learning rate 3e-4 for both networks, no weight decay, Gaussian exploration noise 0.1.
# The action still joins the critic at its second layer: feeding it at the input, as those codebases do
# (network.critic_action_layer=0), scored lower on cartpole_swingup (benchmarks/README.md).
defaults:
  - _self_
  - optional /experiment/obs@_global_: modern_${obs}   # DrQ-v2's conventions from pixels
  - override /exploration: gaussian
compile: auto   # at two torch threads its compiled runs were 1.25x faster (benchmarks/README.md#torch-threads-threadsauto)
network:
  hidden_sizes: [256, 256]
  batch_norm: false
buffer:
  batch_size: 256
target_update:
  tau: 0.005
optim:
  actor:
    lr: 3.0e-4
  critic:
    lr: 3.0e-4
    weight_decay: 0.0
exploration:
  std: 0.1
learner:
  update_order: joint  # the order these presets' committed results were measured with
