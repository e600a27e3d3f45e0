# @package _global_
defaults:
  - override /env: gym
task_name: pendulum
env:
  env_name: Pendulum-v1
total_frames: 20_000
init_random_frames: 1_000
eval_every: 2_000
