# @package _global_
defaults:
  - override /env: gym
task_name: halfcheetah
env:
  env_name: HalfCheetah-v5
reward_range: null                # unbounded
total_frames: 1_000_000
