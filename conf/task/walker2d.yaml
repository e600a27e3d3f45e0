# @package _global_
defaults:
  - override /env: gym
task_name: walker2d
env:
  env_name: Walker2d-v5
reward_range: null                # unbounded
total_frames: 1_000_000
