# @package _global_
defaults:
  - override /env: gym
task_name: inverted_pendulum
env:
  env_name: InvertedPendulum-v5
total_frames: 100_000
