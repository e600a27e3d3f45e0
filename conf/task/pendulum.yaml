# @package _global_
defaults:
  - override /env: gym
task_name: pendulum
env:
  env_name: Pendulum-v1
reward_range: [-16.2736044, 0.0]  # worst case -(angle^2 + 0.1 speed^2 + 0.001 torque^2): angle pi, speed 8, torque 2
total_frames: 20_000
init_random_frames: 1_000
eval_every: 2_000
