# @package _global_
defaults:
  - override /env: gym
task_name: inverted_pendulum
env:
  env_name: InvertedPendulum-v5
reward_range: [0.0, 1.0]          # 1 for every step the pole stays up
total_frames: 100_000
