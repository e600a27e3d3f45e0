# @package _global_
defaults:
  - override /env: gym
task_name: hopper
env:
  env_name: Hopper-v5
reward_range: null                # unbounded
total_frames: 1_000_000
